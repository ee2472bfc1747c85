/* Worker threads of hexsitl's C side: the one threading model of the simulator's batch loop
 * (hexsitl/csrc/batch.c) and of the env core (hexsitl/csrc/env_core.c). No OpenMP runtime.
 *
 * Appended before the code that uses it; the includer defines HX_NAME(s) (a unique symbol
 * prefix), so each library has its own pool. A job is `chunks` independent pieces that the
 * caller and up to threads - 1 workers claim a few at a time with a compare-and-swap on
 * (generation, next chunk). The caller waits only for chunks that were claimed, so a worker that
 * never got a core costs nothing, and a worker that wakes late finds the generation moved on and
 * claims nothing (OpenMP's static schedule instead ends each loop at a barrier that waits for a
 * descheduled thread: a 40x slowdown was measured on 2 shared cores).
 *
 * Waiting is passive: workers sleep on a condition variable between jobs, and the caller, once
 * no chunk is left to claim, sleeps until the last claimed one finishes. Nothing spins, so a
 * thread that waits never takes a core from a thread that works (of this process or another;
 * the semantics OMP_WAIT_POLICY=passive gives OpenMP). After fork() the child sees a different
 * pid and starts its own workers.
 */

#include <pthread.h>
#include <stdatomic.h>
#include <unistd.h>

#define HX_MAX_THREADS 256

typedef void (*HX_NAME(chunk_fn))(const void* job, long c);

static struct {
    pthread_mutex_t lock;
    pthread_cond_t wake;          /* workers: a new generation was published */
    pthread_cond_t finished;      /* caller: the job's last chunk finished */
    pid_t pid;                    /* process that started the workers */
    int workers;                  /* workers started */
    _Atomic unsigned long ticket; /* generation << 32 | next chunk to claim */
    atomic_long done;             /* chunks of the current generation finished */
    atomic_int joined;            /* workers that took part in the current generation */
    /* the current job, written before its generation is published */
    HX_NAME(chunk_fn) fn;
    const void* job;
    long chunks;
    long block;                   /* chunks taken per claim */
    int helpers;                  /* workers allowed to take part */
} HX_NAME(pool) = {PTHREAD_MUTEX_INITIALIZER, PTHREAD_COND_INITIALIZER, PTHREAD_COND_INITIALIZER};

#define HX_POOL HX_NAME(pool)
#define HX_GEN(t) ((t) >> 32)
#define HX_IDX(t) ((long)((t) & 0xffffffffUL))

/* claim and run chunks of generation `gen` until none is left; the thread that finishes the
   job's last chunk wakes the caller */
static void HX_NAME(claim)(unsigned long gen)
{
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
            if (atomic_fetch_add(&HX_POOL.done, last - first) + (last - first) == chunks) {
                pthread_mutex_lock(&HX_POOL.lock);
                pthread_cond_signal(&HX_POOL.finished);
                pthread_mutex_unlock(&HX_POOL.lock);
            }
            t = atomic_load(&HX_POOL.ticket);
        }
    }
}

static void* HX_NAME(worker)(void* arg)
{
    (void)arg;
    pthread_mutex_lock(&HX_POOL.lock);
    unsigned long seen = HX_GEN(atomic_load(&HX_POOL.ticket));
    pthread_mutex_unlock(&HX_POOL.lock);
    for (;;) {
        unsigned long gen;
        pthread_mutex_lock(&HX_POOL.lock);
        while ((gen = HX_GEN(atomic_load(&HX_POOL.ticket))) == seen)
            pthread_cond_wait(&HX_POOL.wake, &HX_POOL.lock);
        pthread_mutex_unlock(&HX_POOL.lock);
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
        pthread_cond_t fresh_wake = PTHREAD_COND_INITIALIZER, fresh_finished = PTHREAD_COND_INITIALIZER;
        HX_POOL.lock = fresh_lock;
        HX_POOL.wake = fresh_wake;
        HX_POOL.finished = fresh_finished;
        HX_POOL.workers = 0;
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
    pthread_mutex_lock(&HX_POOL.lock);
    const unsigned long gen = HX_GEN(atomic_load(&HX_POOL.ticket)) + 1;
    atomic_store(&HX_POOL.ticket, gen << 32); /* publishes the job (sequentially consistent) */
    pthread_cond_broadcast(&HX_POOL.wake);
    pthread_mutex_unlock(&HX_POOL.lock);
    HX_NAME(claim)(gen);
    if (atomic_load(&HX_POOL.done) < chunks) { /* claimed chunks still run on workers */
        pthread_mutex_lock(&HX_POOL.lock);
        while (atomic_load(&HX_POOL.done) < chunks) pthread_cond_wait(&HX_POOL.finished, &HX_POOL.lock);
        pthread_mutex_unlock(&HX_POOL.lock);
    }
    pthread_mutex_unlock(&caller);
}
