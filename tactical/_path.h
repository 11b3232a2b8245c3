/*  tactical/_path.h: a planned path's points on its packed pieces, as
    tactical.guidance.Path.at and guidance._piece_at give them, for
    tactical/_tact.c (a trajectory's sample, the usual tick) and
    tactical/_fit.c (the planner's sampling, the plan record's polyline).
    A piece is PHX_PATH_PIECE doubles (guidance.Path.packed): its kind (0 a
    line, 1 an arc), then x0, y0, x1, y1, L for a line, R, theta0, dtheta,
    L, 0 for an arc.  Each function returns 0, or -1 where the Python raises
    (ZeroDivisionError, ValueError) or could give another value: the caller
    then declines and the Python code runs.  Include after <Python.h> and
    <math.h>; everything here is static. */

#ifndef PHOENIX_TACTICAL_PATH_H
#define PHOENIX_TACTICAL_PATH_H

#define PHX_PATH_PIECE 6

/* guidance._piece_at: point, tangent and curvature vector of piece p at
   arc length s (out: x, y, tx, ty, kx, ky) */
static int
phx_piece_at(const double *p, double s, double out[6])
{ if ( p[0] == 0.0 )
  { double x0 = p[1], y0 = p[2], L = p[5];
    if ( L == 0.0 )
      return -1;				/* ZeroDivisionError */
    double tx = (p[3] - x0) / L, ty = (p[4] - y0) / L;
    out[0] = x0 + tx * s; out[1] = y0 + ty * s; out[2] = tx; out[3] = ty; out[4] = 0.0; out[5] = 0.0;
    return 0;
  }
  double R = p[1], th0 = p[2], dth = p[3];
  if ( R == 0.0 )
    return -1;				/* ZeroDivisionError */
  double sgn = dth > 0 ? 1.0 : -1.0;
  double th = th0 + sgn * s / R;
  if ( !isfinite(th) )
    return -1;				/* math.cos(inf): ValueError; a nan: left to Python */
  double c = cos(th), si = sin(th);
  out[0] = R * c; out[1] = R * si; out[2] = -sgn * si; out[3] = sgn * c; out[4] = -c / R; out[5] = -si / R;
  return 0;
}

/* guidance.Path.at: the path of npieces pieces and length `length` at arc
   length s, clamped to [0, length] */
static int
phx_path_at(const double *pieces, Py_ssize_t npieces, double length, double s, double out[6])
{ if ( npieces == 0 )
    return -1;					/* ValueError: empty path */
  if ( 0.0 > s )
    s = 0.0;
  if ( length < s )
    s = length;
  for(Py_ssize_t i = 0; i < npieces; i++)
  { const double *p = pieces + i * PHX_PATH_PIECE;
    double L = p[0] == 0.0 ? p[5] : p[4];	/* a line's length is its last number, an arc's the one before */
    if ( s <= L || i == npieces - 1 )
      return phx_piece_at(p, L < s ? L : s, out);
    s -= L;
  }
  return -1;					/* unreachable */
}

#endif /* PHOENIX_TACTICAL_PATH_H */
