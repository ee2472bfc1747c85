/* Worker threads of the hexsitl batch loop: chunks are claimed, not assigned.
 *
 * Appended by hexsitl/codegen.py before batch.c (it uses HX_NAME from the generated part).
 * OpenMP's static schedule ends each step at a barrier that waits for every thread to arrive:
 * on a machine whose cores are busy with other processes, a descheduled worker then stalls the
 * step for a whole scheduler time slice (a 40x slowdown was measured on 2 shared cores). Here a
 * step is a job of `chunks` pieces that the caller and the workers claim a few at a time with
 * a compare-and-swap on (generation, next chunk); the caller waits only for chunks that were
 * claimed, so a worker that never got a core costs nothing, and a worker that wakes late finds
 * the generation moved on and claims nothing. Workers spin briefly between jobs, then sleep on
 * a condition variable. After fork() the child sees a different pid and starts its own workers.
 */

#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <time.h>
#include <unistd.h>

#define HX_MAX_THREADS 256
#define HX_SPIN_NS 50000L /* a worker polls for the next job this long, then sleeps */

typedef void (*HX_NAME(chunk_fn))(const void* job, long c);

static struct {
    pthread_mutex_t lock;
    pthread_cond_t wake;
    pid_t pid;                   /* process that started the workers */
    int workers;                 /* workers started */
    _Atomic unsigned long ticket; /* generation << 32 | next chunk to claim */
    atomic_long done;            /* chunks of the current generation finished */
    atomic_int joined;           /* workers that took part in the current generation */
    atomic_int sleeping;
    /* the current job, written before its generation is published */
    HX_NAME(chunk_fn) fn;
    const void* job;
    long chunks;
    long block;                  /* chunks taken per claim */
    int helpers;                 /* workers allowed to take part */
} HX_NAME(pool) = {PTHREAD_MUTEX_INITIALIZER, PTHREAD_COND_INITIALIZER};

#define HX_POOL HX_NAME(pool)
#define HX_GEN(t) ((t) >> 32)
#define HX_IDX(t) ((long)((t) & 0xffffffffUL))

static inline void HX_NAME(relax)(void)
{
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#endif
}

static inline long HX_NAME(now_ns)(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1000000000L + ts.tv_nsec;
}

/* claim and run chunks of generation `gen` until none is left; returns chunks run */
static long HX_NAME(claim)(unsigned long gen)
{
    long ran = 0;
    unsigned long t = atomic_load(&HX_POOL.ticket);
    while (HX_GEN(t) == gen) {
        const HX_NAME(chunk_fn) fn = __atomic_load_n(&HX_POOL.fn, __ATOMIC_RELAXED);
        const void* job = __atomic_load_n(&HX_POOL.job, __ATOMIC_RELAXED);
        const long chunks = __atomic_load_n(&HX_POOL.chunks, __ATOMIC_RELAXED);
        const long block = __atomic_load_n(&HX_POOL.block, __ATOMIC_RELAXED);
        const long first = HX_IDX(t);
        if (first >= chunks) break;
        /* success means the generation was still `gen`, so fn, job, chunks belong to it */
        if (atomic_compare_exchange_weak(&HX_POOL.ticket, &t, t + (unsigned long)block)) {
            const long last = first + block < chunks ? first + block : chunks;
            for (long c = first; c < last; ++c) fn(job, c);
            atomic_fetch_add(&HX_POOL.done, last - first);
            ran += last - first;
            t = atomic_load(&HX_POOL.ticket);
        }
    }
    return ran;
}

static void* HX_NAME(worker)(void* arg)
{
    (void)arg;
    unsigned long seen = HX_GEN(atomic_load(&HX_POOL.ticket));
    for (;;) {
        unsigned long gen;
        const long until = HX_NAME(now_ns)() + HX_SPIN_NS;
        for (long polls = 1; (gen = HX_GEN(atomic_load(&HX_POOL.ticket))) == seen; ++polls) {
            if (polls % 64 || HX_NAME(now_ns)() < until) {
                HX_NAME(relax)();
                continue;
            }
            pthread_mutex_lock(&HX_POOL.lock);
            atomic_fetch_add(&HX_POOL.sleeping, 1);
            while ((gen = HX_GEN(atomic_load(&HX_POOL.ticket))) == seen)
                pthread_cond_wait(&HX_POOL.wake, &HX_POOL.lock);
            atomic_fetch_sub(&HX_POOL.sleeping, 1);
            pthread_mutex_unlock(&HX_POOL.lock);
            break;
        }
        seen = gen;
        if (atomic_fetch_add(&HX_POOL.joined, 1) < __atomic_load_n(&HX_POOL.helpers, __ATOMIC_RELAXED))
            HX_NAME(claim)(gen);
    }
    return NULL;
}

/* start workers up to `wanted`; returns how many run (fewer if threads cannot be created) */
static int HX_NAME(ensure_workers)(int wanted)
{
    if (HX_POOL.pid != getpid()) { /* first use, or a forked child: its parent's workers are gone */
        pthread_mutex_t fresh_lock = PTHREAD_MUTEX_INITIALIZER;
        pthread_cond_t fresh_wake = PTHREAD_COND_INITIALIZER;
        HX_POOL.lock = fresh_lock;
        HX_POOL.wake = fresh_wake;
        HX_POOL.workers = 0;
        atomic_store(&HX_POOL.sleeping, 0);
        HX_POOL.pid = getpid();
    }
    if (wanted > HX_MAX_THREADS - 1) wanted = HX_MAX_THREADS - 1;
    while (HX_POOL.workers < wanted) {
        pthread_t thread;
        pthread_attr_t attr;
        pthread_attr_init(&attr);
        pthread_attr_setdetachstate(&attr, PTHREAD_CREATE_DETACHED);
        const int failed = pthread_create(&thread, &attr, HX_NAME(worker), NULL);
        pthread_attr_destroy(&attr);
        if (failed) break;
        ++HX_POOL.workers;
    }
    return HX_POOL.workers;
}

/* run fn(job, c) for c in [0, chunks) on the caller and up to threads - 1 workers. One job at a
   time per library: concurrent callers are serialised by the caller lock. */
static void HX_NAME(parallel)(HX_NAME(chunk_fn) fn, const void* job, long chunks, int threads)
{
    static pthread_mutex_t caller = PTHREAD_MUTEX_INITIALIZER;
    pthread_mutex_lock(&caller);
    const int helpers = HX_NAME(ensure_workers)(threads - 1);
    __atomic_store_n(&HX_POOL.fn, fn, __ATOMIC_RELAXED);
    __atomic_store_n(&HX_POOL.job, job, __ATOMIC_RELAXED);
    __atomic_store_n(&HX_POOL.chunks, chunks, __ATOMIC_RELAXED);
    /* about 8 claims per thread: few atomic operations, small imbalance at the end */
    const long block = chunks / (8L * threads);
    __atomic_store_n(&HX_POOL.block, block > 0 ? block : 1, __ATOMIC_RELAXED);
    __atomic_store_n(&HX_POOL.helpers, helpers < threads - 1 ? helpers : threads - 1, __ATOMIC_RELAXED);
    atomic_store(&HX_POOL.done, 0);
    atomic_store(&HX_POOL.joined, 0);
    const unsigned long gen = HX_GEN(atomic_load(&HX_POOL.ticket)) + 1;
    atomic_store(&HX_POOL.ticket, gen << 32); /* publishes the job (sequentially consistent) */
    if (atomic_load(&HX_POOL.sleeping) > 0) {
        pthread_mutex_lock(&HX_POOL.lock);
        pthread_cond_broadcast(&HX_POOL.wake);
        pthread_mutex_unlock(&HX_POOL.lock);
    }
    HX_NAME(claim)(gen);
    const long until = HX_NAME(now_ns)() + HX_SPIN_NS;
    for (long polls = 1; atomic_load(&HX_POOL.done) < chunks; ++polls) {
        if (polls % 64 || HX_NAME(now_ns)() < until) HX_NAME(relax)();
        else sched_yield(); /* a claimed chunk is still running on a descheduled worker */
    }
    pthread_mutex_unlock(&caller);
}
