/*  sim/_rk4.h: one classical RK4 step of the world's plant, in plain C99.

    Shared by sim/_plant.c (the step alone, sim.dynamics.rk4_plant_step) and
    sim/_world.c (a whole tick of sub-steps).  The same floating-point
    operations, in the same order, as sim.dynamics.rk4_plant_step_python, so
    the same bits (tests/test_sim_dynamics.py, tests/test_sim_tick_compiled.py):

      - every expression is the Python one with the same parenthesisation
        (C and Python both evaluate a * b * c as (a * b) * c);
      - cos and sin are the C library's, which is what math.cos/math.sin call;
      - the build (Makefile) passes -ffp-contract=off, so no multiply-add is
        fused, and x86-64 does double arithmetic in SSE2 registers (no x87
        extended precision).

    The equations are Marco & Healey eqs 1-3, 5, 7 with heave and thruster
    lag; sim/dynamics.py states them, the state layout and the units.
*/

#ifndef PHOENIX_SIM_RK4_H
#define PHOENIX_SIM_RK4_H

#include <math.h>

#define RK4_N_STATE 13
#define RK4_N_CONST 18
#define RK4_N_CMD 7

/* Constants and held command (sim.dynamics._kernel's bindings). */
typedef struct
{ double iMx, bx, iMy, by, iIz, bpsi, ax, ay, apsi, iMz, bz, az, buoy;
  double al, ar, ab, as, av;
  double ql, qr, qb, qs, qv, cX, cY;
} rk4_plant;

/* Bind the 18 constants of sim.dynamics.plant_constants and the 7 held
   command values (V|V| of ls, rs, blr, slr, vert, then X_c, Y_c). */
static inline void
rk4_bind(rk4_plant *p, const double k[RK4_N_CONST], const double cmd[RK4_N_CMD])
{ p->iMx = k[0]; p->bx = k[1]; p->iMy = k[2]; p->by = k[3]; p->iIz = k[4]; p->bpsi = k[5];
  p->ax = k[6]; p->ay = k[7]; p->apsi = k[8]; p->iMz = k[9]; p->bz = k[10]; p->az = k[11];
  p->buoy = k[12]; p->al = k[13]; p->ar = k[14]; p->ab = k[15]; p->as = k[16]; p->av = k[17];
  p->ql = cmd[0]; p->qr = cmd[1]; p->qb = cmd[2]; p->qs = cmd[3]; p->qv = cmd[4];
  p->cX = cmd[5]; p->cY = cmd[6];
}

/* The derivatives: d[0..10] = (du, dv, dr, dX, dY, dw, dW_ls, dW_rs,
   dW_blr, dW_slr, dW_vert), exactly as the Python kernel's f(). */
static inline void
rk4_kernel(const rk4_plant *p, double u, double v, double r, double psi, double w,
	   double wl, double wr, double wb, double ws, double wv, double d[11])
{ double tl = wl * fabs(wl);
  double tr = wr * fabs(wr);
  double tb = wb * fabs(wb);
  double ts = ws * fabs(ws);
  double tv = wv * fabs(wv);
  double c = cos(psi);
  double s = sin(psi);

  d[0]  = (p->ax * (tl + tr) - p->bx * u * fabs(u)) * p->iMx;		/* eq 1 */
  d[1]  = (p->ay * (tb + ts) - p->by * v * fabs(v)) * p->iMy;		/* eq 2 */
  d[2]  = (p->apsi * (tb - ts) - p->bpsi * r * fabs(r)) * p->iIz;	/* eq 3 */
  d[3]  = c * u - s * v + p->cX;					/* eqs 5, 7 */
  d[4]  = s * u + c * v + p->cY;
  d[5]  = (2.0 * p->az * tv - p->bz * w * fabs(w) - p->buoy) * p->iMz;	/* heave */
  d[6]  = p->al * (p->ql - tl);						/* thruster lag */
  d[7]  = p->ar * (p->qr - tr);
  d[8]  = p->ab * (p->qb - tb);
  d[9]  = p->as * (p->qs - ts);
  d[10] = p->av * (p->qv - tv);
}

/* One RK4 step of length h from y; the state after it in out (out may not
   alias y).  k1 .. k4 as in sim.dynamics.rk4_plant_step_python; (dpsi, dd)
   = (r, w) of the stage's state. */
static inline void
rk4_step(const rk4_plant *p, const double y[RK4_N_STATE], double h, double out[RK4_N_STATE])
{ double u = y[0], v = y[1], r = y[2], X = y[3], Y = y[4], psi = y[5];
  double w = y[6], dd = y[7], wl = y[8], wr = y[9], wb = y[10], ws = y[11], wv = y[12];
  double hh = 0.5 * h;
  double k1[11], k2[11], k3[11], k4[11];

  rk4_kernel(p, u, v, r, psi, w, wl, wr, wb, ws, wv, k1);
  double r1 = r, w1 = w;
  double u2 = u + hh * k1[0], v2 = v + hh * k1[1], rr2 = r + hh * k1[2];
  double psi2 = psi + hh * r1, ww2 = w + hh * k1[5];
  rk4_kernel(p, u2, v2, rr2, psi2, ww2, wl + hh * k1[6], wr + hh * k1[7],
	     wb + hh * k1[8], ws + hh * k1[9], wv + hh * k1[10], k2);
  double r2 = rr2, w2 = ww2;
  double u3 = u + hh * k2[0], v3 = v + hh * k2[1], rr3 = r + hh * k2[2];
  double psi3 = psi + hh * r2, ww3 = w + hh * k2[5];
  rk4_kernel(p, u3, v3, rr3, psi3, ww3, wl + hh * k2[6], wr + hh * k2[7],
	     wb + hh * k2[8], ws + hh * k2[9], wv + hh * k2[10], k3);
  double r3 = rr3, w3 = ww3;
  double u4 = u + h * k3[0], v4 = v + h * k3[1], rr4 = r + h * k3[2];
  double psi4 = psi + h * r3, ww4 = w + h * k3[5];
  rk4_kernel(p, u4, v4, rr4, psi4, ww4, wl + h * k3[6], wr + h * k3[7],
	     wb + h * k3[8], ws + h * k3[9], wv + h * k3[10], k4);
  double r4 = rr4, w4 = ww4;
  double h6 = h / 6.0;

#define RK4_COMB(x0, a) ((x0) + h6 * ((a##1) + 2.0 * ((a##2) + (a##3)) + (a##4)))
#define RK4_KC(i) (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
  out[0]  = u + h6 * RK4_KC(0);
  out[1]  = v + h6 * RK4_KC(1);
  out[2]  = r + h6 * RK4_KC(2);
  out[3]  = X + h6 * RK4_KC(3);
  out[4]  = Y + h6 * RK4_KC(4);
  out[5]  = RK4_COMB(psi, r);
  out[6]  = w + h6 * RK4_KC(5);
  out[7]  = RK4_COMB(dd, w);
  out[8]  = wl + h6 * RK4_KC(6);
  out[9]  = wr + h6 * RK4_KC(7);
  out[10] = wb + h6 * RK4_KC(8);
  out[11] = ws + h6 * RK4_KC(9);
  out[12] = wv + h6 * RK4_KC(10);
#undef RK4_KC
#undef RK4_COMB
}

#endif
