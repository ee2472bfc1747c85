/* The fields of hxe_env, in order: the one description of the struct that hexsitl/csrc/env_core.c
 * declares and hexsitl/env/cstruct.py mirrors with ctypes (it parses this file). cstruct.py also
 * compares the compiled struct (HXE(fields): name, offset, size and C type of each field, from
 * offsetof, sizeof and _Generic) with its mirror field by field when it loads the library.
 *
 *   HXE_FIELD(kind, name)          one value
 *   HXE_ARRAY(kind, name, count)   a fixed array of count values
 * kinds: I64 int64_t, U64 uint64_t, F64 double, CF64P const double*, F64P double*,
 *        I64P int64_t*, U8P unsigned char*, VOIDP void*
 * One entry per line (cstruct.py reads the entries with a regular expression).
 */
/* sizes and settings */
HXE_FIELD(I64, n_envs)
HXE_FIELD(I64, nx)
HXE_FIELD(I64, nu)
HXE_FIELD(I64, n_params)
HXE_FIELD(I64, n_gates)
HXE_FIELD(I64, episode_steps)
HXE_FIELD(I64, paper)
HXE_FIELD(I64, loop)
HXE_FIELD(I64, randomise)
HXE_FIELD(I64, hover_start)
HXE_FIELD(I64, threads)
/* hexsitl.env.config.CrashReason values */
HXE_FIELD(I64, reason_none)
HXE_FIELD(I64, reason_oob)
HXE_FIELD(I64, reason_nonfinite)
HXE_FIELD(I64, reason_timeout)
HXE_FIELD(I64, reason_finished)
/* draw indices of the counter RNG (hexsitl/env/starts.py D_*) */
HXE_FIELD(I64, draw_gate)
HXE_FIELD(I64, draw_gate_pick)
HXE_FIELD(I64, draw_pos)
HXE_FIELD(I64, draw_vel)
HXE_FIELD(I64, draw_att)
HXE_FIELD(I64, draw_rates)
HXE_FIELD(U64, seed)
HXE_FIELD(F64, dt)
HXE_FIELD(F64, crash_reward)
HXE_FIELD(F64, rate_penalty)
HXE_FIELD(F64, random_gate)
HXE_FIELD(F64, start_yaw)
HXE_FIELD(F64, start_offset)
/* a state entry beyond this magnitude counts as diverged (hexsitl.env.core.DIVERGED) */
HXE_FIELD(F64, diverged)
HXE_ARRAY(F64, start_pos, 3)
HXE_ARRAY(F64, lo, 3)
HXE_ARRAY(F64, hi, 3)
HXE_ARRAY(F64, pos_w, 3)
HXE_ARRAY(F64, vel_w, 3)
HXE_ARRAY(F64, att_w, 3)
HXE_ARRAY(F64, rate_w, 3)
/* track tables: gate_pos/gate_normal (G, 3); gate_yaw/cos/sin/half (G,); gate_next (G, 4) =
   observation entries 12-15 while gate g is the target */
HXE_FIELD(CF64P, gate_pos)
HXE_FIELD(CF64P, gate_yaw)
HXE_FIELD(CF64P, gate_cos)
HXE_FIELD(CF64P, gate_sin)
HXE_FIELD(CF64P, gate_normal)
HXE_FIELD(CF64P, gate_half)
HXE_FIELD(CF64P, gate_next)
/* bodies: params packed per physics chunk (ceil(N / chunk), np, chunk), the chunk dividing
   HXE_BLOCK; hover_quat (N, 4); hover_omega (N, nu); physics: the Simulator's compiled batch */
HXE_FIELD(CF64P, params)
HXE_FIELD(CF64P, hover_quat)
HXE_FIELD(CF64P, hover_omega)
HXE_FIELD(VOIDP, physics)
/* env state (N,) each, states (N, nx) */
HXE_FIELD(F64P, states)
HXE_FIELD(F64P, ep_return)
HXE_FIELD(F64P, lap_time_sum)
HXE_FIELD(F64P, d_prev)
HXE_FIELD(I64P, episode)
HXE_FIELD(I64P, target)
HXE_FIELD(I64P, t)
HXE_FIELD(I64P, gates)
HXE_FIELD(I64P, lap_start)
HXE_FIELD(I64P, laps)
/* scratch: commands (N, nu), prev_pos (N, 3), invalid (N,) */
HXE_FIELD(F64P, commands)
HXE_FIELD(F64P, prev_pos)
HXE_FIELD(U8P, invalid)
/* outputs: obs and terminal_obs (N, 16); the rest (N,); ep values valid where done */
HXE_FIELD(F64P, obs)
HXE_FIELD(F64P, reward)
HXE_FIELD(F64P, terminal_obs)
HXE_FIELD(F64P, out_return)
HXE_FIELD(F64P, out_lap_time)
HXE_FIELD(U8P, terminated)
HXE_FIELD(U8P, truncated)
HXE_FIELD(U8P, done)
HXE_FIELD(I64P, out_length)
HXE_FIELD(I64P, out_gates)
HXE_FIELD(I64P, out_laps)
HXE_FIELD(I64P, out_crash)
