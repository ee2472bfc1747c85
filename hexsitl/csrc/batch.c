/* Batch loop of the hexsitl compiled simulator: steps N bodies over contiguous row-major buffers.
 *
 * This file is appended by hexsitl/cbuild/codegen.py to the kernel it generates from the CasADi
 * model (models/dynamics.py); it is not compiled on its own. The generated part defines:
 *   HX_PREFIX    unique symbol prefix, e.g. hexsitl_0123456789ab_
 *   HX_NX, HX_NU, HX_NP   state, command and parameter sizes of one body
 *   HX_CHUNK     bodies per chunk (a multiple of the SIMD width)
 *   HX_SUBSTEPS  integrator substeps per control step
 *   HX_NAME(eval)(xs, us, ps, xo, stride, j)  one body's substep, reading entry k of body j at
 *                [k * stride + j] (stride = HX_CHUNK inside a chunk, 1 for a single body)
 * A control step is HX_SUBSTEPS substeps with the command held, the same sequence of operations
 * as the CasADi function discrete_step(config, n), which unrolls the substeps symbolically.
 *
 * Layout: x (N, HX_NX), u (N, HX_NU), p (N, HX_NP), x_out (N, HX_NX), all float64 row-major,
 * invalid (N,) bytes. Each chunk of HX_CHUNK bodies is transposed into local structure-of-arrays
 * buffers so that the compiler vectorises the kernel across bodies; the tail chunk is padded with
 * copies of its first body. x_out may be the same buffer as x (a chunk is read before it is
 * written). A body whose state or command on input, or whose state on output, holds a NaN or an
 * infinity gets invalid[i] = 1 and x_out row i = its input row unchanged; otherwise invalid[i] = 0.
 *
 * Exported (the library is built with -fvisibility=hidden): HX_NAME(batch) (parameters as
 * rows), HX_NAME(batch_packed) (parameters already in chunk layout, see there) and
 * HX_NAME(sizes).
 */

#define HX_EXPORT __attribute__((visibility("default")))
/* below this many chunks (8 bodies each: about 15 us of work) per thread, handing work to
   threads costs about as much as it saves */
#define HX_MIN_CHUNKS_PER_THREAD 32
#define HX_ALIGN __attribute__((aligned(64)))

/* finiteness without isfinite(), which -ffinite-math-only style flags would fold away:
   v * 0 is +-0 for every finite v and NaN for NaN and +-inf; a sum of such terms is 0 iff all
   were finite. */
static inline void HX_NAME(flag_nonfinite)(const double* restrict a, long rows, double* restrict acc)
{
    for (long k = 0; k < rows; ++k) {
#pragma omp simd
        for (long j = 0; j < HX_CHUNK; ++j) acc[j] += a[k * HX_CHUNK + j] * 0.0;
    }
}

/* rows [i0, i0 + m) of a (N, width) row-major array into dst (width, HX_CHUNK); rows past m
   repeat row i0 so that padded lanes compute on valid data */
static inline void HX_NAME(gather)(const double* restrict src, long width, long i0, long m,
                                   double* restrict dst)
{
    if (m == HX_CHUNK) {
        const double* base = src + i0 * width;
        for (long k = 0; k < width; ++k) {
#pragma omp simd
            for (long j = 0; j < HX_CHUNK; ++j) dst[k * HX_CHUNK + j] = base[j * width + k];
        }
        return;
    }
    for (long j = 0; j < HX_CHUNK; ++j) {
        const double* row = src + (i0 + (j < m ? j : 0)) * width;
        for (long k = 0; k < width; ++k) dst[k * HX_CHUNK + j] = row[k];
    }
}

/* one chunk: ps is the chunk's parameters in (HX_NP, HX_CHUNK) layout */
static inline void HX_NAME(chunk)(const double* x, const double* restrict u,
                                  const double* restrict ps, double* x_out,
                                  unsigned char* restrict invalid, long i0, long m)
{
    double xs[HX_NX * HX_CHUNK] HX_ALIGN;
    double us[HX_NU * HX_CHUNK] HX_ALIGN;
    double xo[HX_NX * HX_CHUNK] HX_ALIGN;
    double acc[HX_CHUNK] HX_ALIGN;

    HX_NAME(gather)(x, HX_NX, i0, m, xs);
    HX_NAME(gather)(u, HX_NU, i0, m, us);
#pragma omp simd
    for (long j = 0; j < HX_CHUNK; ++j) HX_NAME(eval)(xs, us, ps, xo, HX_CHUNK, j);
#if HX_SUBSTEPS > 1
    double xm[HX_NX * HX_CHUNK] HX_ALIGN;
    for (int sub = 1; sub < HX_SUBSTEPS; ++sub) {
        for (long k = 0; k < HX_NX * HX_CHUNK; ++k) xm[k] = xo[k];
#pragma omp simd
        for (long j = 0; j < HX_CHUNK; ++j) HX_NAME(eval)(xm, us, ps, xo, HX_CHUNK, j);
    }
#endif

    for (long j = 0; j < HX_CHUNK; ++j) acc[j] = 0.0;
    HX_NAME(flag_nonfinite)(xs, HX_NX, acc);
    HX_NAME(flag_nonfinite)(us, HX_NU, acc);
    HX_NAME(flag_nonfinite)(xo, HX_NX, acc);
    int any_bad = 0;
    for (long j = 0; j < m; ++j) {
        const unsigned char bad = !(acc[j] == 0.0);
        invalid[i0 + j] = bad;
        any_bad |= bad;
    }
    if (m == HX_CHUNK && !any_bad) {
        double* base = x_out + i0 * HX_NX;
        for (long j = 0; j < HX_CHUNK; ++j) {
            for (long k = 0; k < HX_NX; ++k) base[j * HX_NX + k] = xo[k * HX_CHUNK + j];
        }
        return;
    }
    for (long j = 0; j < m; ++j) {
        const double* src = invalid[i0 + j] ? xs : xo;
        for (long k = 0; k < HX_NX; ++k) x_out[(i0 + j) * HX_NX + k] = src[k * HX_CHUNK + j];
    }
}

/* One body: x (HX_NX,), u (HX_NU,), p (HX_NP,) -> x_next (HX_NX,); no finiteness check;
   x_next may be x. Hidden in the simulator library; callable from other code compiled into the
   same library (an FMU wrapper, say). */
void HX_NAME(step)(const double* x, const double* u, const double* p, double* x_next)
{
    double xm[HX_NX];
    for (long k = 0; k < HX_NX; ++k) xm[k] = x[k];
    for (int sub = 0; sub < HX_SUBSTEPS; ++sub) {
        HX_NAME(eval)(xm, u, p, x_next, 1, 0);
        for (long k = 0; k < HX_NX; ++k) xm[k] = x_next[k];
    }
}

/* the arguments of one batch call, shared by the threads that run its chunks */
typedef struct {
    const double* x;
    const double* u;
    const double* p; /* rows (N, HX_NP), or packed (chunks, HX_NP, HX_CHUNK) */
    double* x_out;
    unsigned char* invalid;
    long n;
} HX_NAME(job_t);

static void HX_NAME(rows_chunk)(const void* arg, long c)
{
    const HX_NAME(job_t)* job = arg;
    double ps[HX_NP * HX_CHUNK] HX_ALIGN;
    const long i0 = c * HX_CHUNK;
    const long m = job->n - i0 < HX_CHUNK ? job->n - i0 : HX_CHUNK;
    HX_NAME(gather)(job->p, HX_NP, i0, m, ps);
    HX_NAME(chunk)(job->x, job->u, ps, job->x_out, job->invalid, i0, m);
}

static void HX_NAME(packed_chunk)(const void* arg, long c)
{
    const HX_NAME(job_t)* job = arg;
    const long i0 = c * HX_CHUNK;
    const long m = job->n - i0 < HX_CHUNK ? job->n - i0 : HX_CHUNK;
    HX_NAME(chunk)(job->x, job->u, job->p + c * HX_NP * HX_CHUNK, job->x_out, job->invalid, i0, m);
}

static void HX_NAME(run)(HX_NAME(chunk_fn) fn, const HX_NAME(job_t)* job, int threads)
{
    const long chunks = (job->n + HX_CHUNK - 1) / HX_CHUNK;
    if (threads > 1 && chunks >= HX_MIN_CHUNKS_PER_THREAD * threads) {
        HX_NAME(parallel)(fn, job, chunks, threads);
        return;
    }
    for (long c = 0; c < chunks; ++c) fn(job, c);
}

/* N bodies with parameters as rows p (N, HX_NP). */
HX_EXPORT void HX_NAME(batch)(const double* x, const double* u, const double* p, double* x_out,
                              unsigned char* invalid, long n, int threads)
{
    const HX_NAME(job_t) job = {x, u, p, x_out, invalid, n};
    HX_NAME(run)(HX_NAME(rows_chunk), &job, threads);
}

/* N bodies with parameters packed per chunk: packed (ceil(N / HX_CHUNK), HX_NP, HX_CHUNK),
   entry [c][k][j] = p[c * HX_CHUNK + j][k], the tail chunk padded with valid rows. Packing once
   when the bodies are set saves the transposition of 6 n + 24 values per body and step. */
HX_EXPORT void HX_NAME(batch_packed)(const double* x, const double* u, const double* packed,
                                     double* x_out, unsigned char* invalid, long n, int threads)
{
    const HX_NAME(job_t) job = {x, u, packed, x_out, invalid, n};
    HX_NAME(run)(HX_NAME(packed_chunk), &job, threads);
}

/* Identification for the loader: sizes baked into this library. */
HX_EXPORT void HX_NAME(sizes)(long* out)
{
    out[0] = HX_NX;
    out[1] = HX_NU;
    out[2] = HX_NP;
    out[3] = HX_CHUNK;
    out[4] = HX_SUBSTEPS;
}
