/* The few MPI calls of liggghts-engine (src/mpi.rs), behind plain C functions: OpenMPI's
 * MPI_COMM_WORLD is a macro over a global object, which Rust cannot name, so nothing of MPI's
 * types crosses into Rust. Compiled by build.rs with mpicc's flags (docs/SCALING.md).
 *
 * License: GPL-2.0-or-later, as the rest of liggghts-engine (it links LIGGGHTS). */

#include <limits.h>
#include <mpi.h>
#include <stdint.h>
#include <stdlib.h>
#include <time.h>

#include <liggghts/library.h>

/* MPI_SUCCESS, or MPI's error code. Initialises MPI when nobody has: under mpirun every rank
 * joins MPI_COMM_WORLD; a plain start is a singleton world of one.
 *
 * A rank waiting in a collective yields its core (OpenMPI's mpi_yield_when_idle) unless the
 * user set the parameter: the ranks share the cores with the fluid engine and with whatever
 * else runs, and a rank spinning on a core its peer needs makes every LIGGGHTS step wait for
 * the scheduler (the settling bed on 2 ranks of a loaded 2-core machine: 53 s spinning, 10 s
 * yielding; docs/SCALING.md). */
int cfddem_mpi_init(int *rank, int *size) {
  int initialized = 0;
  MPI_Initialized(&initialized);
  if (!initialized) {
    setenv("OMPI_MCA_mpi_yield_when_idle", "1", 0);
    /* Only the main thread calls MPI (iceoryx2's threads never do). */
    int provided = 0;
    int rc = MPI_Init_thread(NULL, NULL, MPI_THREAD_FUNNELED, &provided);
    if (rc != MPI_SUCCESS) return rc;
  }
  MPI_Comm_rank(MPI_COMM_WORLD, rank);
  MPI_Comm_size(MPI_COMM_WORLD, size);
  return MPI_SUCCESS;
}

/* One LIGGGHTS instance on all ranks of MPI_COMM_WORLD (collective). */
void cfddem_lammps_open_world(int argc, char **argv, void **ptr) {
  lammps_open(argc, argv, MPI_COMM_WORLD, ptr);
}

/* Waits for a non-blocking request without spinning a core: MPI_Test at once for a while (the
 * next message of a burst comes within microseconds), then sleeps between tests, from 20 us up
 * to 1 ms. A rank waiting here while rank 0 waits for the fluid engine leaves the cores to the
 * fluid and to rank 0. */
static int wait_politely(MPI_Request *req) {
  int done = 0;
  long sleep_ns = 20000;
  for (int spin = 0; spin < 2000; spin++) {
    int rc = MPI_Test(req, &done, MPI_STATUS_IGNORE);
    if (rc != MPI_SUCCESS) return rc;
    if (done) return MPI_SUCCESS;
  }
  for (;;) {
    int rc = MPI_Test(req, &done, MPI_STATUS_IGNORE);
    if (rc != MPI_SUCCESS) return rc;
    if (done) return MPI_SUCCESS;
    struct timespec ts = {0, sleep_ns};
    nanosleep(&ts, NULL);
    if (sleep_ns < 1000000) sleep_ns *= 2;
  }
}

/* Broadcasts len bytes of buf from rank root to all ranks of MPI_COMM_WORLD (collective), in
 * pieces below INT_MAX bytes. */
int cfddem_mpi_bcast(void *buf, uint64_t len, int root) {
  const uint64_t piece = (uint64_t)1 << 30;
  char *p = (char *)buf;
  while (len > 0) {
    int n = (int)(len < piece ? len : piece);
    MPI_Request req;
    int rc = MPI_Ibcast(p, n, MPI_BYTE, root, MPI_COMM_WORLD, &req);
    if (rc != MPI_SUCCESS) return rc;
    rc = wait_politely(&req);
    if (rc != MPI_SUCCESS) return rc;
    p += n;
    len -= (uint64_t)n;
  }
  return MPI_SUCCESS;
}

/* Element-wise maximum of n ints over all ranks, in place (collective). */
int cfddem_mpi_allreduce_max_int(int *buf, int n) {
  return MPI_Allreduce(MPI_IN_PLACE, buf, n, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
}

/* Ends every rank of the job with code (does not return). */
void cfddem_mpi_abort(int code) { MPI_Abort(MPI_COMM_WORLD, code); }

/* Finalises MPI once, if it was initialised (collective). */
int cfddem_mpi_finalize(void) {
  int initialized = 0, finalized = 0;
  MPI_Initialized(&initialized);
  MPI_Finalized(&finalized);
  if (initialized && !finalized) return MPI_Finalize();
  return MPI_SUCCESS;
}
