/*
 * cs_user_cfddem.c: the user sources of the Code_Saturne fluid engine of the nZVI CFD-DEM
 * co-simulation (engines/code-saturne-engine). GPL-2.0-or-later (README.md of that folder).
 *
 * Code_Saturne 6.0 calls these functions; they speak the coupling protocol through the C
 * interface libcfddem_coupling (coupling-capi/include/cfddem_coupling.h; PROTOCOL.md, "The C
 * interface"), on rank 0 only:
 *
 *   cs_user_model           reads cfddem-case.txt (written by the launcher), laminar flow
 *   cs_user_parameters      opens the fluid endpoint (rank 0), takes the time step, the number
 *                           of steps, density and viscosity from the scene (broadcast)
 *   cs_user_periodicity     periodic axes as translations by face joining
 *   cs_f_user_boundary_conditions_  velocity inlet, pressure outlet, wall
 *   cs_user_initialization  the initial flow; the handshake; Particles(0)
 *   cs_user_source_terms    the particles' momentum (two-way), the driving gradient, the
 *                           solid cells held at rest
 *   cs_user_extra_operations  end of step n: samples the flow at each particle, answers
 *                           Fluid(n), receives Particles(n), maps it onto the cells
 *
 * The grid is the Cartesian grid of the launcher's mesh: every cell is found by its centre's
 * (i, j, k), so rank 0 works on global arrays in that order and the other ranks only add
 * their cells into them (a sum over the ranks) and read the sources back (a broadcast).
 */

/* nanosleep (bcast_from_rank0). */
#define _POSIX_C_SOURCE 200809L

#include "cs_defs.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "cs_headers.h"

#include "cfddem_coupling.h"

BEGIN_C_DECLS

#define ENGINE_NAME "code-saturne-engine"
#define ENGINE_VERSION "0.1.0"
#define PARAMETERS_FILE "cfddem-case.txt"

/* One side of the box: its kind, inlet velocity, outlet pressure. */
typedef struct {
  char kind[16];
  double u[3];
  double p;
} side_t;

/* What the launcher wrote (engines/code-saturne-engine/code-saturne-engine,
 * write_parameters), and the run's state. */
static struct {
  char scene[4096], run_id[64], record[4096], out[4096], porosity_file[4096];
  char periodic_weight[32];
  double end_time_s;
  int n[3];
  double origin[3], h[3];
  int periodic[3];
  double initial_velocity[3];
  double driving_gradient[3];
  int two_way;
  double min_fluid_fraction;
  /* The mapping kernel's half-width (fluid-solver's, docs/COUPLING.md): map_half_width_m for
   * every particle, or, when map_per_diameter > 0, that many diameters of each particle. */
  double map_half_width_m;
  double map_per_diameter;
  side_t sides[6];

  /* Rank 0 only. */
  CfddemEndpoint *ep;
  CfddemCaseInfo info;
  CfddemParticleState *particles;
  CfddemFluidSample *samples;
  size_t count;
  FILE *csv;
  FILE *dp_csv; /* fluid_pressure_drop.csv, when x is not periodic */

  /* Every rank: the global cell index of each local cell. */
  cs_lnum_t *global_of_local;
  cs_lnum_t n_global;
  /* Global arrays (in (i, j, k) order, i fastest). */
  double *porosity;      /* the solids' open fraction */
  double *source;        /* 3 per cell: momentum source on the fluid, N */
  double *particle_vol;  /* particle volume mapped into the cell, m^3 (rank 0) */
  double *fields;        /* 7 per cell: u, grad p, fluid volume fraction (rank 0) */
  int steps;
  double dt;
} S;

static const char *SIDE_NAMES[6] = {"x_min", "x_max", "y_min", "y_max", "z_min", "z_max"};
/* The face groups of the sides: the preprocessor names them by the gmsh physical numbers the
 * launcher gives them (write_mesh: x_min = 1 .. z_max = 6). */
static const char *SIDE_GROUPS[6] = {"1", "2", "3", "4", "5", "6"};
/* The faces between fluid cells and the solids' (removed) cells: the grains' walls. */
static const char *SOLID_WALL_GROUP = "8";

/* Ends the run after an error on rank 0: tells the peer why (Abort), prints the one line the
 * runner shows, and stops every rank. */
static void
fail(const char *fmt, ...)
{
  char message[2048], reason[2300];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(message, sizeof message, fmt, ap);
  va_end(ap);
  if (S.ep != NULL) {
    snprintf(reason, sizeof reason, ENGINE_NAME ": %s", message);
    cfddem_abort(S.ep, reason);
    cfddem_close(S.ep);
    S.ep = NULL;
  }
  fprintf(stderr, ENGINE_NAME ": error: %s\n", message);
  fflush(stderr);
  cs_exit(EXIT_FAILURE);
}

/* The library's last error, as the run's error. */
static void
fail_library(const char *what)
{
  char message[1024];
  snprintf(message, sizeof message, "%s", cfddem_last_error_message());
  fail("%s: %s", what, message);
}

/* Reads cfddem-case.txt, once: the first of the user functions Code_Saturne calls does it
 * (the periodicity is defined before the model). */
static void
read_parameters(void)
{
  static int done = 0;
  if (done)
    return;
  done = 1;
  FILE *f = fopen(PARAMETERS_FILE, "r");
  char line[8192], key[64];
  if (f == NULL) {
    fprintf(stderr, ENGINE_NAME ": error: %s is missing: start the engine through its "
                    "launcher engines/code-saturne-engine/code-saturne-engine\n",
            PARAMETERS_FILE);
    cs_exit(EXIT_FAILURE);
  }
  memset(&S, 0, sizeof S);
  S.end_time_s = NAN;
  while (fgets(line, sizeof line, f) != NULL) {
    char *rest;
    line[strcspn(line, "\n")] = '\0';
    if (sscanf(line, "%63s", key) != 1)
      continue;
    rest = line + strlen(key);
    while (*rest == ' ')
      rest++;
    if (strcmp(key, "scene") == 0)
      snprintf(S.scene, sizeof S.scene, "%s", rest);
    else if (strcmp(key, "run_id") == 0)
      snprintf(S.run_id, sizeof S.run_id, "%s", rest);
    else if (strcmp(key, "end_time") == 0)
      S.end_time_s = strtod(rest, NULL);
    else if (strcmp(key, "record") == 0)
      snprintf(S.record, sizeof S.record, "%s", rest);
    else if (strcmp(key, "out") == 0)
      snprintf(S.out, sizeof S.out, "%s", rest);
    else if (strcmp(key, "porosity") == 0)
      snprintf(S.porosity_file, sizeof S.porosity_file, "%s", rest);
    else if (strcmp(key, "periodic_weight") == 0)
      snprintf(S.periodic_weight, sizeof S.periodic_weight, "%s", rest);
    else if (strcmp(key, "cells") == 0)
      sscanf(rest, "%d %d %d", &S.n[0], &S.n[1], &S.n[2]);
    else if (strcmp(key, "origin") == 0)
      sscanf(rest, "%lf %lf %lf", &S.origin[0], &S.origin[1], &S.origin[2]);
    else if (strcmp(key, "cell_size") == 0)
      sscanf(rest, "%lf %lf %lf", &S.h[0], &S.h[1], &S.h[2]);
    else if (strcmp(key, "periodic") == 0)
      sscanf(rest, "%d %d %d", &S.periodic[0], &S.periodic[1], &S.periodic[2]);
    else if (strcmp(key, "initial_velocity") == 0)
      sscanf(rest, "%lf %lf %lf", &S.initial_velocity[0], &S.initial_velocity[1],
             &S.initial_velocity[2]);
    else if (strcmp(key, "driving_gradient") == 0)
      sscanf(rest, "%lf %lf %lf", &S.driving_gradient[0], &S.driving_gradient[1],
             &S.driving_gradient[2]);
    else if (strcmp(key, "two_way") == 0)
      S.two_way = atoi(rest);
    else if (strcmp(key, "min_fluid_fraction") == 0)
      S.min_fluid_fraction = strtod(rest, NULL);
    else if (strcmp(key, "mapping") == 0)
      sscanf(rest, "%lf %lf", &S.map_half_width_m, &S.map_per_diameter);
    else if (strcmp(key, "boundary") == 0) {
      char side[16], kind[16];
      double u[3], p;
      if (sscanf(rest, "%15s %15s %lf %lf %lf %lf", side, kind, &u[0], &u[1], &u[2], &p) == 6)
        for (int s = 0; s < 6; s++)
          if (strcmp(side, SIDE_NAMES[s]) == 0) {
            snprintf(S.sides[s].kind, sizeof S.sides[s].kind, "%s", kind);
            memcpy(S.sides[s].u, u, sizeof u);
            S.sides[s].p = p;
          }
    }
  }
  fclose(f);
  S.n_global = (cs_lnum_t)S.n[0] * S.n[1] * S.n[2];
}

/* Global index of the cell holding x, or -1 outside a non-periodic side. Periodic axes
 * wrap. */
static cs_lnum_t
cell_of(const double x[3])
{
  int c[3];
  for (int k = 0; k < 3; k++) {
    int i = (int)floor((x[k] - S.origin[k]) / S.h[k]);
    if (S.periodic[k])
      i = ((i % S.n[k]) + S.n[k]) % S.n[k];
    else if (i < 0 || i >= S.n[k])
      return -1;
    c[k] = i;
  }
  return c[0] + (cs_lnum_t)S.n[0] * (c[1] + (cs_lnum_t)S.n[1] * c[2]);
}

/* Index along axis k of a neighbour: wrapped (periodic) or clamped. */
static int
axis_index(int k, int i)
{
  if (S.periodic[k])
    return ((i % S.n[k]) + S.n[k]) % S.n[k];
  return i < 0 ? 0 : (i >= S.n[k] ? S.n[k] - 1 : i);
}

static double
cell_volume(void)
{
  return S.h[0] * S.h[1] * S.h[2];
}

/*----------------------------------------------------------------------------*/

void
cs_user_model(void)
{
  read_parameters();
  cs_turb_model_t *turb = cs_get_glob_turb_model();
  turb->iturb = CS_TURB_NONE;
}

/* CFDDEM_CS_OPTIONS: Code_Saturne's numerical options for a study of their effect, as
 * "NAME=VALUE" separated by spaces or commas (README.md of this folder, "The paper's pack"):
 * the Stokes model's arak, ivisse, ipucou, iphydr, irevmc, the space discretisation's imrgra,
 * imvisf, the velocity-pressure loop's nterup, epsup, and vel.KEY or p.KEY for a key of the
 * velocity's or the pressure's equation (cs_var_cal_opt_t). Unset, Code_Saturne's defaults
 * (setup.log lists them). */
static void
apply_study_options(void)
{
  const char *env = getenv("CFDDEM_CS_OPTIONS");
  if (env == NULL || env[0] == '\0')
    return;
  char buf[4096];
  snprintf(buf, sizeof buf, "%s", env);
  cs_stokes_model_t *sm = cs_get_glob_stokes_model();
  cs_space_disc_t *sd = cs_get_glob_space_disc();
  cs_piso_t *piso = cs_get_glob_piso();
  const int key = cs_field_key_id("var_cal_opt");
  for (char *tok = strtok(buf, " ,"); tok != NULL; tok = strtok(NULL, " ,")) {
    char name[64];
    double v;
    if (sscanf(tok, "%63[^=]=%lf", name, &v) != 2)
      fail("CFDDEM_CS_OPTIONS: `%s` is not NAME=VALUE", tok);
    char *dot = strchr(name, '.');
    if (dot != NULL) {
      *dot = '\0';
      const char *opt = dot + 1;
      if (strcmp(name, "vel") != 0 && strcmp(name, "p") != 0)
        fail("CFDDEM_CS_OPTIONS: `%s`: the equation is vel or p", tok);
      cs_field_t *f = strcmp(name, "vel") == 0 ? CS_F_(vel) : CS_F_(p);
      cs_var_cal_opt_t o;
      cs_field_get_key_struct(f, key, &o);
#define INT_KEY(x) else if (strcmp(opt, #x) == 0) o.x = (int)v
#define REAL_KEY(x) else if (strcmp(opt, #x) == 0) o.x = v
      if (0) {
      }
      INT_KEY(iconv);
      INT_KEY(isstpc);
      INT_KEY(ischcv);
      INT_KEY(nswrgr);
      INT_KEY(nswrsm);
      INT_KEY(imrgra);
      INT_KEY(imligr);
      INT_KEY(ircflu);
      INT_KEY(iwgrec);
      REAL_KEY(blencv);
      REAL_KEY(epsilo);
      REAL_KEY(epsrsm);
      REAL_KEY(epsrgr);
      REAL_KEY(climgr);
      REAL_KEY(extrag);
      else fail("CFDDEM_CS_OPTIONS: `%s`: no such key of an equation", tok);
#undef INT_KEY
#undef REAL_KEY
      cs_field_set_key_struct(f, key, &o);
    } else if (strcmp(name, "arak") == 0)
      sm->arak = v;
    else if (strcmp(name, "ivisse") == 0)
      sm->ivisse = (int)v;
    else if (strcmp(name, "ipucou") == 0)
      sm->ipucou = (int)v;
    else if (strcmp(name, "iphydr") == 0)
      sm->iphydr = (int)v;
    else if (strcmp(name, "irevmc") == 0)
      sm->irevmc = (int)v;
    else if (strcmp(name, "imrgra") == 0)
      sd->imrgra = (int)v;
    else if (strcmp(name, "imvisf") == 0)
      sd->imvisf = (int)v;
    else if (strcmp(name, "nterup") == 0)
      piso->nterup = (int)v;
    else if (strcmp(name, "epsup") == 0)
      piso->epsup = v;
    else
      fail("CFDDEM_CS_OPTIONS: `%s`: no such option", tok);
  }
  if (cs_glob_rank_id <= 0)
    fprintf(stderr, ENGINE_NAME ": Code_Saturne's options set from CFDDEM_CS_OPTIONS: %s\n", env);
}

void
cs_user_parameters(cs_domain_t *domain)
{
  double info[5] = {0, 0, 0, 0, 0};
  if (cs_glob_rank_id <= 0) {
    int rc = cfddem_open(CFDDEM_ROLE_FLUID, S.scene, S.run_id, S.end_time_s,
                         strcmp(S.record, "-") == 0 ? NULL : S.record, ENGINE_NAME,
                         ENGINE_VERSION, &S.ep);
    if (rc != CFDDEM_OK) {
      fprintf(stderr, ENGINE_NAME ": error: %s\n", cfddem_last_error_message());
      fflush(stderr);
      /* A scene error is bad input (exit status 2), as for every engine. */
      cs_exit(rc == CFDDEM_ERR_SCENE || rc == CFDDEM_ERR_BAD_ARGUMENT ? 2 : EXIT_FAILURE);
    }
    if (cfddem_case_info(S.ep, &S.info) != CFDDEM_OK)
      fail_library("case info");
    info[0] = (double)S.info.coupling_steps;
    info[1] = S.info.dt_fluid_s;
    info[2] = S.info.fluid_density_kg_m3;
    info[3] = S.info.fluid_viscosity_pa_s;
    info[4] = (double)S.info.particle_capacity;
  }
  cs_parall_bcast(0, 5, CS_DOUBLE, info);
  S.steps = (int)info[0];
  S.dt = info[1];

  cs_time_step_options_t *time_opt = cs_get_glob_time_step_options();
  time_opt->idtvar = 0; /* uniform and constant: the coupling step */
  domain->time_step->dt_ref = S.dt;
  domain->time_step->nt_max = S.steps;

  cs_fluid_properties_t *fp = cs_get_glob_fluid_properties();
  fp->ro0 = info[2];
  fp->viscl0 = info[3];
  fp->irovar = 0;
  fp->ivivar = 0;
  /* No gravity in the fluid: the pressure is without its hydrostatic part, and buoyancy is
   * the DEM's (PROTOCOL.md section 3.3, pressure_gradient_pa_m). */
  cs_physical_constants_t *pc = cs_get_glob_physical_constants();
  pc->gravity[0] = pc->gravity[1] = pc->gravity[2] = 0.0;
  apply_study_options();
}

void
cs_user_periodicity(void)
{
  const char *groups[3] = {"1 or 2", "3 or 4", "5 or 6"};
  read_parameters();
  for (int k = 0; k < 3; k++) {
    if (!S.periodic[k])
      continue;
    double t[3] = {0.0, 0.0, 0.0};
    t[k] = S.n[k] * S.h[k];
    /* Conformal faces: a small fraction and the default plane angle join them exactly. */
    cs_join_perio_add_translation(groups[k], 0.1, 25.0, 0, 0, t);
  }
}

/* The global index of each local cell (from its centre) and the solids' porosity, once the
 * mesh is built. */
static void
ensure_mesh_maps(void)
{
  if (S.global_of_local != NULL)
    return;
  const cs_mesh_t *m = cs_glob_mesh;
  const cs_real_3_t *cen = (const cs_real_3_t *)cs_glob_mesh_quantities->cell_cen;
  BFT_MALLOC(S.global_of_local, m->n_cells_with_ghosts, cs_lnum_t);
  for (cs_lnum_t c = 0; c < m->n_cells; c++) {
    cs_lnum_t g = cell_of(cen[c]);
    if (g < 0)
      fail("cell %ld at (%g, %g, %g) m lies outside the scene's box", (long)c, cen[c][0],
           cen[c][1], cen[c][2]);
    S.global_of_local[c] = g;
  }
  BFT_MALLOC(S.porosity, S.n_global, double);
  BFT_MALLOC(S.source, 3 * S.n_global, double);
  memset(S.source, 0, 3 * S.n_global * sizeof(double));
  FILE *f = fopen(S.porosity_file, "r");
  if (f == NULL)
    fail("%s: cannot read the porosity", S.porosity_file);
  for (cs_lnum_t g = 0; g < S.n_global; g++) {
    if (fscanf(f, "%lf", &S.porosity[g]) != 1)
      fail("%s: %ld values, the grid has %ld cells", S.porosity_file, (long)g, (long)S.n_global);
  }
  fclose(f);
}

/* NOTE: Code_Saturne 6.0 calls the Fortran user routine cs_f_user_boundary_conditions
 * (cs_user_boundary_conditions.f90) first, and its library default stops the run ("must be
 * completed"). Debian's package needs no Fortran compiler if the routine is defined here, under
 * the name gfortran gives it, with its Fortran arguments: icodcl(nfabor, nvar),
 * itypfb(nfabor), rcodcl(nfabor, nvar, 3), column-major (the f90 template's declarations). */
void
cs_f_user_boundary_conditions_(const int *nvar, const int *nscal, const int *icodcl, int *itrifb,
                               int *itypfb, int *izfppp, double *dt, double *rcodcl);

void
cs_f_user_boundary_conditions_(const int *nvar, const int *nscal, const int *icodcl, int *itrifb,
                               int *itypfb, int *izfppp, double *dt, double *rcodcl)
{
  CS_UNUSED(nvar);
  CS_UNUSED(icodcl);
  CS_UNUSED(nscal);
  CS_UNUSED(itrifb);
  CS_UNUSED(izfppp);
  CS_UNUSED(dt);
  const cs_lnum_t n_b_faces = cs_glob_mesh->n_b_faces;
  const int keyvar = cs_field_key_id("variable_id");
  const int ivar_u = cs_field_get_key_int(CS_F_(vel), keyvar) - 1;
  cs_lnum_t n_faces = 0;
  cs_lnum_t *faces = NULL;
  BFT_MALLOC(faces, n_b_faces, cs_lnum_t);
  for (int s = 0; s < 6; s++) {
    const side_t *side = &S.sides[s];
    if (strcmp(side->kind, "periodic") == 0 || side->kind[0] == '\0')
      continue;
    cs_selector_get_b_face_list(SIDE_GROUPS[s], &n_faces, faces);
    for (cs_lnum_t i = 0; i < n_faces; i++) {
      cs_lnum_t f = faces[i];
      if (strcmp(side->kind, "inlet") == 0) {
        itypfb[f] = CS_INLET;
        for (int c = 0; c < 3; c++)
          rcodcl[(ivar_u + c) * n_b_faces + f] = side->u[c];
      } else if (strcmp(side->kind, "outlet") == 0) {
        /* Code_Saturne's outlet: pressure at the reference, velocity zero-gradient. The level
         * `pressure_pa` does not enter the samples (they carry the gradient only). */
        itypfb[f] = CS_OUTLET;
      } else {
        itypfb[f] = CS_SMOOTHWALL;
      }
    }
  }
  /* The solids' walls: no-slip, on the faces of the staircase, as fluid-solver's. */
  cs_selector_get_b_face_list(SOLID_WALL_GROUP, &n_faces, faces);
  for (cs_lnum_t i = 0; i < n_faces; i++)
    itypfb[faces[i]] = CS_SMOOTHWALL;
  BFT_FREE(faces);
}

/* Broadcasts `count` doubles from rank 0, the other ranks waiting for them without spinning.
 * NOTE: rank 0 reaches this after waiting for the DEM (a whole DEM interval); in a blocking
 * collective OpenMPI's other ranks would busy-poll a core meanwhile, taking it from the DEM
 * engine on a machine with few cores. They poll a non-blocking broadcast every 0.2 ms. */
static void
bcast_from_rank0(double *buf, int count)
{
#if defined(HAVE_MPI)
  if (cs_glob_n_ranks > 1) {
    MPI_Request request;
    int done = 0;
    MPI_Ibcast(buf, count, MPI_DOUBLE, 0, cs_glob_mpi_comm, &request);
    for (;;) {
      MPI_Test(&request, &done, MPI_STATUS_IGNORE);
      if (done)
        break;
      struct timespec pause = {0, 200000};
      nanosleep(&pause, NULL);
    }
  }
#else
  CS_UNUSED(buf);
  CS_UNUSED(count);
#endif
}

/* The kernel of a particle at x with half-width L on the cell centres: per axis the cells
 * within L, weight 1 - |x - x_cell| / L, their products times what each cell can hold (1 for
 * a fluid cell, 0 for a solid one), renormalised to one, into `nodes` / `weights`; widened to
 * 2 L, then 4 L when no fluid cell is in reach. Returns the count, 0 when none is. The same
 * kernel as fluid-solver's (fluid-solver/src/coupling.rs, `kernel`; docs/COUPLING.md,
 * "Particle-to-grid mapping"), on Code_Saturne's collocated cells. */
static size_t
kernel(const double x[3], double half_width, cs_lnum_t **nodes, double **weights, size_t *cap)
{
  for (double widen = 1.0; widen <= 4.0; widen *= 2.0) {
    int lo[3], hi[3];
    double sx[3], w[3];
    for (int a = 0; a < 3; a++) {
      sx[a] = (x[a] - S.origin[a]) / S.h[a] - 0.5;
      w[a] = widen * half_width / S.h[a];
      lo[a] = (int)ceil(sx[a] - w[a]);
      hi[a] = (int)floor(sx[a] + w[a]);
    }
    size_t need = (size_t)(hi[0] - lo[0] + 1) * (hi[1] - lo[1] + 1) * (hi[2] - lo[2] + 1);
    if (need > *cap) {
      *cap = need;
      *nodes = realloc(*nodes, need * sizeof **nodes);
      *weights = realloc(*weights, need * sizeof **weights);
      if (*nodes == NULL || *weights == NULL)
        fail("out of memory for the mapping kernel (%lu cells)", (unsigned long)need);
    }
    size_t n = 0;
    double total = 0.0;
    for (int k = lo[2]; k <= hi[2]; k++)
      for (int j = lo[1]; j <= hi[1]; j++)
        for (int i = lo[0]; i <= hi[0]; i++) {
          int idx[3] = {i, j, k};
          double weight = 1.0;
          for (int a = 0; a < 3; a++) {
            weight *= 1.0 - fabs(sx[a] - idx[a]) / w[a];
            if (S.periodic[a])
              idx[a] = axis_index(a, idx[a]);
            else if (idx[a] < 0 || idx[a] >= S.n[a])
              weight = 0.0;
          }
          if (!(weight > 0.0))
            continue;
          cs_lnum_t g = idx[0] + (cs_lnum_t)S.n[0] * (idx[1] + (cs_lnum_t)S.n[1] * idx[2]);
          weight *= S.porosity[g];
          if (!(weight > 0.0))
            continue;
          (*nodes)[n] = g;
          (*weights)[n] = weight;
          total += weight;
          n++;
        }
    if (total > 0.0) {
      for (size_t q = 0; q < n; q++)
        (*weights)[q] /= total;
      return n;
    }
  }
  return 0;
}

/* Maps the particles just received onto the cells (rank 0), then hands the sources to every
 * rank. Each particle's volume (the fluid fraction the DEM sees) and the opposite of the
 * momentum it took from the fluid over the interval, over dt, go to the fluid cells around it
 * with the tent kernel of fluid-solver (`kernel`), so both are conserved exactly and a
 * particle next to a grain or a side puts all of both into the fluid. */
static void
map_particles(void)
{
  const cs_lnum_t n = S.n_global;
  if (cs_glob_rank_id <= 0) {
    memset(S.source, 0, 3 * n * sizeof(double));
    memset(S.particle_vol, 0, n * sizeof(double));
    static cs_lnum_t *nodes = NULL;
    static double *weights = NULL;
    static size_t cap = 0;
    double floor_m = fmin(S.map_half_width_m, fmax(S.h[0], fmax(S.h[1], S.h[2])));
    /* What the particles hand over, against what the cells took (checked below). */
    double given[4] = {0.0, 0.0, 0.0, 0.0}, scale[4] = {0.0, 0.0, 0.0, 0.0};
    for (size_t p = 0; p < S.count; p++) {
      const CfddemParticleState *q = &S.particles[p];
      double r = q->radius_m;
      /* Its own size, unless the scene fixes one kernel for all; never narrower than a cell
       * or the fixed kernel, whichever is less (fluid-solver's rule). */
      double half_width = S.map_per_diameter > 0.0 && r > 0.0
                            ? fmax(S.map_per_diameter * 2.0 * r, floor_m)
                            : S.map_half_width_m;
      size_t n_nodes = kernel(q->position_m, half_width, &nodes, &weights, &cap);
      if (n_nodes == 0)
        fail("particle %lu at (%g, %g, %g) m has no fluid cell within four times the mapping "
             "kernel (coupling.mapping_half_width_m = %g m): is it inside a solid? Widen the "
             "kernel or check the DEM walls",
             (unsigned long)q->id, q->position_m[0], q->position_m[1], q->position_m[2],
             half_width);
      double volume = 4.0 / 3.0 * cs_math_pi * r * r * r;
      given[3] += volume;
      scale[3] += volume;
      for (int k = 0; k < 3; k++) {
        given[k] -= q->momentum_from_fluid_n_s[k] / S.dt;
        scale[k] += fabs(q->momentum_from_fluid_n_s[k] / S.dt);
      }
      for (size_t i = 0; i < n_nodes; i++) {
        cs_lnum_t c = nodes[i];
        S.particle_vol[c] += volume * weights[i];
        if (S.two_way)
          for (int k = 0; k < 3; k++)
            S.source[3 * c + k] -= q->momentum_from_fluid_n_s[k] / S.dt * weights[i];
      }
    }
    /* The mapping conserves volume and momentum to round-off (fluid-solver's momentum balance
     * stops its run above 1e-10, docs/COUPLING.md): a kernel that lost a share into a cell
     * Code_Saturne does not have would show here. */
    double taken[4] = {0.0, 0.0, 0.0, 0.0};
    for (cs_lnum_t c = 0; c < n; c++) {
      taken[3] += S.particle_vol[c];
      if (S.two_way)
        for (int k = 0; k < 3; k++)
          taken[k] += S.source[3 * c + k];
    }
    for (int k = S.two_way ? 0 : 3; k < 4; k++)
      if (fabs(taken[k] - given[k]) > 1e-10 * scale[k])
        fail("the mapping lost %s: the cells took %.17g of %.17g (relative %.3g)",
             k == 3 ? "particle volume" : "momentum", taken[k], given[k],
             fabs(taken[k] - given[k]) / scale[k]);
    /* coupling.periodic_weight (docs/COUPLING.md, "Gravity along a periodic axis"): along a
     * periodic axis gravity acts on, the fluid gets back what the particles took along it,
     * per column of cells (`column`) or over the whole box (`mean-pressure-gradient`),
     * spread by fluid volume. */
    if (S.two_way && strcmp(S.periodic_weight, "none") != 0) {
      for (int k = 0; k < 3; k++) {
        if (!S.periodic[k] || !(fabs(S.info.gravity_m_s2[k]) > 0.0))
          continue;
        int a = (k + 1) % 3, b = (k + 2) % 3;
        int whole = strcmp(S.periodic_weight, "mean-pressure-gradient") == 0;
        cs_lnum_t n_cols = whole ? 1 : (cs_lnum_t)S.n[a] * S.n[b];
        double *total = calloc((size_t)n_cols, sizeof(double));
        double *open = calloc((size_t)n_cols, sizeof(double));
        if (total == NULL || open == NULL)
          fail("out of memory for the periodic weight balance");
        for (int pass = 0; pass < 2; pass++)
          for (cs_lnum_t c = 0; c < n; c++) {
            int idx[3] = {(int)(c % S.n[0]), (int)((c / S.n[0]) % S.n[1]),
                          (int)(c / ((cs_lnum_t)S.n[0] * S.n[1]))};
            cs_lnum_t col = whole ? 0 : idx[a] + (cs_lnum_t)S.n[a] * idx[b];
            if (pass == 0) {
              total[col] += S.source[3 * c + k];
              open[col] += S.porosity[c];
            } else if (open[col] > 0.0)
              S.source[3 * c + k] -= total[col] * S.porosity[c] / open[col];
          }
        free(total);
        free(open);
      }
    }
  }
  bcast_from_rank0(S.source, (int)(3 * n));
}

/* Waits for Particles(n) and maps it. */
static void
receive_particles(void)
{
  if (cs_glob_rank_id <= 0) {
    if (cfddem_fluid_receive(S.ep, S.particles, (size_t)S.info.particle_capacity, &S.count)
        != CFDDEM_OK)
      fail_library("receiving the particles");
  }
  map_particles();
}

/* One row of fluid_timeseries.csv per Particles message: the momentum the particles took
 * from the fluid over the interval that ended (rank 0). */
static void
write_series_row(int n)
{
  double j[3] = {0.0, 0.0, 0.0};
  for (size_t p = 0; p < S.count; p++)
    for (int k = 0; k < 3; k++)
      j[k] += S.particles[p].momentum_from_fluid_n_s[k];
  fprintf(S.csv, "%.17g,%lu,%.17g,%.17g,%.17g\n", n * S.dt, (unsigned long)S.count, j[0], j[1],
          j[2]);
}

void
cs_user_initialization(cs_domain_t *domain)
{
  CS_UNUSED(domain);
  const cs_mesh_t *m = cs_glob_mesh;
  cs_real_3_t *u = (cs_real_3_t *)CS_F_(vel)->val;
  ensure_mesh_maps();
  for (cs_lnum_t c = 0; c < m->n_cells_with_ghosts; c++)
    for (int k = 0; k < 3; k++)
      u[c][k] = S.initial_velocity[k];

  if (cs_glob_rank_id <= 0) {
    char path[4200];
    S.particles = calloc((size_t)S.info.particle_capacity, sizeof *S.particles);
    S.samples = calloc((size_t)S.info.particle_capacity, sizeof *S.samples);
    S.particle_vol = calloc((size_t)S.n_global, sizeof(double));
    S.fields = calloc((size_t)S.n_global * 7, sizeof(double));
    snprintf(path, sizeof path, "%s/fluid_timeseries.csv", S.out);
    S.csv = fopen(path, "w");
    if (S.particles == NULL || S.samples == NULL || S.particle_vol == NULL || S.fields == NULL)
      fail("out of memory for the particle buffers");
    if (S.csv == NULL)
      fail("%s: cannot write output", path);
    fputs("time_s,particles,momentum_to_particles_x_n_s,momentum_to_particles_y_n_s,"
          "momentum_to_particles_z_n_s\n",
          S.csv);
    if (!S.periodic[0]) {
      snprintf(path, sizeof path, "%s/fluid_pressure_drop.csv", S.out);
      S.dp_csv = fopen(path, "w");
      if (S.dp_csv == NULL)
        fail("%s: cannot write output", path);
      fputs("time_s,inlet_pressure_pa,outlet_pressure_pa,pressure_drop_pa,inlet_face_pressure_pa,"
            "outlet_face_pressure_pa,face_pressure_drop_pa\n",
            S.dp_csv);
    }
    if (cfddem_connect(S.ep) != CFDDEM_OK) {
      /* A refused handshake has told the peer already. */
      fprintf(stderr, ENGINE_NAME ": error: %s\n", cfddem_last_error_message());
      fflush(stderr);
      cfddem_close(S.ep);
      S.ep = NULL;
      cs_exit(EXIT_FAILURE);
    }
    fprintf(stderr, ENGINE_NAME ": fluid run starts: %d steps of %g s on %ld cells, %d rank(s)\n",
            S.steps, S.dt, (long)S.n_global, cs_glob_n_ranks);
  }
  receive_particles();
  if (cs_glob_rank_id <= 0)
    write_series_row(0);
}

void
cs_user_source_terms(cs_domain_t *domain, int f_id, cs_real_t *st_exp, cs_real_t *st_imp)
{
  CS_UNUSED(domain);
  CS_UNUSED(st_imp);
  if (f_id != CS_F_(vel)->id)
    return;
  const cs_mesh_t *m = cs_glob_mesh;
  const cs_real_t *vol = cs_glob_mesh_quantities->cell_vol;
  cs_real_3_t *st = (cs_real_3_t *)st_exp;
  for (cs_lnum_t c = 0; c < m->n_cells; c++) {
    cs_lnum_t g = S.global_of_local[c];
    double fluid_vol = vol[c] * S.porosity[g];
    for (int k = 0; k < 3; k++) {
      /* p = p_periodic + G . x: the uniform part of the gradient drives the fluid volume. */
      st[c][k] -= S.driving_gradient[k] * fluid_vol;
      if (S.two_way)
        st[c][k] += S.source[3 * g + k];
    }
  }
}

/* Fills the global fields (u, grad p, fluid fraction) on rank 0 from every rank's cells. */
static void
gather_fields(void)
{
  const cs_mesh_t *m = cs_glob_mesh;
  const cs_real_3_t *u = (const cs_real_3_t *)CS_F_(vel)->val;
  cs_real_3_t *grad = NULL;
  BFT_MALLOC(grad, m->n_cells_with_ghosts, cs_real_3_t);
  cs_field_gradient_scalar(CS_F_(p), false, 1, true, grad);
  double *f = NULL;
  BFT_MALLOC(f, 7 * S.n_global, double);
  memset(f, 0, 7 * S.n_global * sizeof(double));
  for (cs_lnum_t c = 0; c < m->n_cells; c++) {
    cs_lnum_t g = S.global_of_local[c];
    for (int k = 0; k < 3; k++) {
      f[7 * g + k] = u[c][k];
      f[7 * g + 3 + k] = grad[c][k] + S.driving_gradient[k];
    }
  }
  BFT_FREE(grad);
  cs_parall_sum((int)(7 * S.n_global), CS_DOUBLE, f);
  if (cs_glob_rank_id <= 0) {
    const double v = cell_volume();
    for (cs_lnum_t g = 0; g < S.n_global; g++) {
      /* One-way (a prescribed flow): the particles do not displace the fluid. */
      double eps = S.porosity[g] - (S.two_way ? S.particle_vol[g] / v : 0.0);
      f[7 * g + 6] = eps < S.min_fluid_fraction ? S.min_fluid_fraction : (eps > 1.0 ? 1.0 : eps);
    }
    memcpy(S.fields, f, 7 * S.n_global * sizeof(double));
  }
  BFT_FREE(f);
}

/* Trilinear interpolation of the cell-centred fields at x (rank 0): out[0..7), as nested
 * a + t (b - a), exact for a uniform field (a prescribed flow is answered bit for bit). */
static void
interpolate(const double x[3], double out[7])
{
  int i0[3], i1[3];
  double t[3];
  for (int k = 0; k < 3; k++) {
    double s = (x[k] - S.origin[k]) / S.h[k] - 0.5;
    int i = (int)floor(s);
    t[k] = s - i;
    i0[k] = axis_index(k, i);
    i1[k] = axis_index(k, i + 1);
  }
#define CELL(a, b, c) (a + (cs_lnum_t)S.n[0] * (b + (cs_lnum_t)S.n[1] * c))
#define LERP(a, b, w) ((a) + (w) * ((b) - (a)))
  for (int q = 0; q < 7; q++) {
    double f[2][2];
    for (int b = 0; b < 2; b++)
      for (int c = 0; c < 2; c++) {
        int j = b ? i1[1] : i0[1], k = c ? i1[2] : i0[2];
        f[b][c] = LERP(S.fields[7 * CELL(i0[0], j, k) + q], S.fields[7 * CELL(i1[0], j, k) + q],
                       t[0]);
      }
    double g0 = LERP(f[0][0], f[1][0], t[1]), g1 = LERP(f[0][1], f[1][1], t[1]);
    out[q] = LERP(g0, g1, t[2]);
  }
#undef LERP
#undef CELL
}

/* The fluid-volume mean pressure of the first and the last layer of cells along x (the
 * inlet and outlet sides of a channel), and their difference, one row per step into
 * fluid_pressure_drop.csv (rank 0). The layers' centres lie h/2 inside the sides; the
 * area-mean pressures of the sides' faces follow (fluid-solver's inlet and outlet pressures,
 * its fluid_flux.csv), the face value a + b p of Code_Saturne's boundary condition. */
static void
write_pressure_drop(int n)
{
  if (S.periodic[0])
    return;
  const cs_mesh_t *m = cs_glob_mesh;
  const cs_real_t *vol = cs_glob_mesh_quantities->cell_vol;
  const cs_real_t *surf = cs_glob_mesh_quantities->b_face_surf;
  const cs_real_t *p = CS_F_(p)->val;
  const cs_real_t *a = CS_F_(p)->bc_coeffs->a, *b = CS_F_(p)->bc_coeffs->b;
  double sums[8] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  for (cs_lnum_t c = 0; c < m->n_cells; c++) {
    cs_lnum_t g = S.global_of_local[c];
    int i = (int)(g % S.n[0]);
    double w = vol[c] * S.porosity[g];
    if (i == 0) {
      sums[0] += w * p[c];
      sums[1] += w;
    }
    if (i == S.n[0] - 1) {
      sums[2] += w * p[c];
      sums[3] += w;
    }
  }
  cs_lnum_t n_faces = 0;
  cs_lnum_t *faces = NULL;
  BFT_MALLOC(faces, m->n_b_faces, cs_lnum_t);
  for (int side = 0; side < 2; side++) {
    cs_selector_get_b_face_list(SIDE_GROUPS[side], &n_faces, faces);
    for (cs_lnum_t q = 0; q < n_faces; q++) {
      cs_lnum_t f = faces[q];
      sums[4 + 2 * side] += surf[f] * (a[f] + b[f] * p[m->b_face_cells[f]]);
      sums[5 + 2 * side] += surf[f];
    }
  }
  BFT_FREE(faces);
  cs_parall_sum(8, CS_DOUBLE, sums);
  if (cs_glob_rank_id <= 0 && S.dp_csv != NULL && sums[1] > 0.0 && sums[3] > 0.0) {
    double in = sums[0] / sums[1], out = sums[2] / sums[3];
    double in_face = sums[5] > 0.0 ? sums[4] / sums[5] : NAN;
    double out_face = sums[7] > 0.0 ? sums[6] / sums[7] : NAN;
    fprintf(S.dp_csv, "%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n", n * S.dt, in, out, in - out,
            in_face, out_face, in_face - out_face);
    fflush(S.dp_csv);
  }
}

void
cs_user_extra_operations(cs_domain_t *domain)
{
  const int n = domain->time_step->nt_cur;
  gather_fields();
  write_pressure_drop(n);
  if (cs_glob_rank_id <= 0) {
    /* Fluid(n) answers Particles(n - 1), in its order. */
    for (size_t p = 0; p < S.count; p++) {
      double v[7];
      interpolate(S.particles[p].position_m, v);
      double eps = v[6] < S.min_fluid_fraction ? S.min_fluid_fraction : (v[6] > 1.0 ? 1.0 : v[6]);
      if (cfddem_fluid_sample(S.ep, &S.particles[p], v, eps, v + 3, &S.samples[p]) != CFDDEM_OK)
        fail_library("building a fluid sample");
    }
    if (cfddem_fluid_send(S.ep, S.samples, S.count) != CFDDEM_OK)
      fail_library("sending the fluid samples");
    if (cfddem_advance(S.ep) != CFDDEM_OK)
      fail_library("advancing the step");
  }
  receive_particles();
  if (cs_glob_rank_id <= 0) {
    write_series_row(n);
    if (n >= S.steps) {
      if (fclose(S.csv) != 0)
        fail("%s/fluid_timeseries.csv: cannot write output", S.out);
      S.csv = NULL;
      if (S.dp_csv != NULL && fclose(S.dp_csv) != 0)
        fail("%s/fluid_pressure_drop.csv: cannot write output", S.out);
      S.dp_csv = NULL;
      if (cfddem_finalize(S.ep) != CFDDEM_OK) {
        fprintf(stderr, ENGINE_NAME ": error: %s\n", cfddem_last_error_message());
        cfddem_close(S.ep);
        S.ep = NULL;
        cs_exit(EXIT_FAILURE);
      }
      cfddem_close(S.ep);
      S.ep = NULL;
      fprintf(stderr, ENGINE_NAME ": fluid run finished\n");
    }
  }
}

END_C_DECLS
