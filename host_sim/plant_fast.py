"""C twin of :func:`pygen.core.model.state_derivative`, fixed-step RK4 and the closed loop.

The simulator spends almost all of its time in the plant: a 60 s run at 1 ms
with RK4 is 240,000 derivative evaluations, far too many for numpy with a 5x5
``np.linalg.solve`` each. This module compiles (cffi, cached by content hash)
a small C library:

``pg_derivative``  the corrected Kane model of :mod:`pygen.core.model` in closed form, or a
                   linear model ``ds = A s + B (F - trim + f_e)`` (10 states).
``pg_rk4``         ``nsub`` classical RK4 sub-steps with force and f_e held.
``pg_run``         the sampled loop: measure v (delay, noise), e = r - v_meas, call the
                   controller, hold its force over the period while integrating.

The closed form uses the block structure of the mass matrix. With
``m = m_c + m_L`` and the cable Jacobian ``J`` (3x2), the Schur complement of
the translational block ``m I`` is ``S = Mpp - (m_L^2 / m) J^T J``; because
``J^T J = L^2 diag(cos^2 theta, 1)``, ``S`` is diagonal:
``S = diag(L^2 m_L (m_c/m) cos^2 theta + xi sin^2 theta, L^2 m_L m_c / m)``. Then
``a_p = S^-1 (rhs_p - (m_L/m) J^T rhs_t)`` and ``a_t = (rhs_t - m_L J a_p) / m``.

The controller is called through ``pg_ctrl_fn`` (doubles in, doubles out): either
``pg_f32_ctrl``, a per-controller adapter compiled against the generated header
that rounds e to float32 and calls ``NAME_step`` of a module built by
:func:`host_sim.cffi_build.build_host_module` through a correctly typed function
pointer, or ``pg_py_ctrl``, a cffi ``extern "Python"`` callback into any Python
controller. Both run the same C loop.
"""
from __future__ import annotations

import hashlib
import sys
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np

from pygen.core.errors import BuildError
from pygen.core.linearise import LinearPlant
from pygen.core.model import PlantParams

from host_sim.cffi_build import HOST_CFLAGS, compile_cached

__all__ = [
    "PLANT_KINDS",
    "PlantModule",
    "FastPlant",
    "load_plant_module",
    "nonlinear_plant",
    "linear_plant",
]

PLANT_KINDS = ("nonlinear", "linear")

# Declarations shared by the C header and the cffi cdef (so they cannot drift).
_DECLS = """\
typedef struct {
    int kind;          /* 0: nonlinear Kane model, 1: linear A, B around trim */
    double m_c, m_L, L, g, d, xi;
    double A[100];     /* linear: 10 x 10, row-major */
    double B[30];      /* linear: 10 x 3, row-major */
    double trim[3];    /* linear: force [N] the model was linearised at */
} pg_plant_t;
typedef int (*pg_ctrl_fn)(void *ctx, const double *e, double *u);
void pg_derivative(const pg_plant_t *p, const double *s, const double *force,
                   const double *f_env, double *ds);
void pg_rk4(const pg_plant_t *p, double *s, const double *force, const double *f_env,
            double h, int nsub);
int pg_run(const pg_plant_t *p, pg_ctrl_fn ctrl, void *ctx, double *s, double *vbuf,
           int delay, int n, int nsub, double dt, const double *r, const double *f_env,
           const double *noise, double *xs, double *es, double *us, int *st, int *status);
"""

_HEADER = "#ifndef PG_PLANT_H\n#define PG_PLANT_H\n" + _DECLS + "#endif\n"

_CORE = r"""
#include <math.h>
#include <string.h>
#include "pg_plant.h"

/* pygen.core.model.state_derivative in closed form; s = [x y z phi theta vx vy vz dphi dtheta]. */
static void nonlinear(const pg_plant_t *p, const double *s, const double *force,
                      const double *f_env, double *ds)
{
    const double phi = s[3], th = s[4], dphi = s[8], dth = s[9];
    const double sp = sin(phi), cp = cos(phi), st = sin(th), ct = cos(th);
    const double L = p->L, mL = p->m_L, m = p->m_c + p->m_L;
    const double k = p->xi - L * L * mL;
    const double s2t = sin(2.0 * th);
    const double lgm = L * p->g * mL;
    double rt[3], rp[2], ap[2], jtr[2], ja[3];
    int i;

    /* rhs = -C nu - G - D nu + tau + tau_a */
    rt[0] = -(mL * L * (-st * dth * dth));
    rt[1] = -(mL * L * (sp * ct * dphi * dphi + 2.0 * cp * st * dphi * dth + sp * ct * dth * dth));
    rt[2] = -(mL * L * (-cp * ct * dphi * dphi + 2.0 * sp * st * dphi * dth - cp * ct * dth * dth))
            + p->g * m;
    rp[0] = -(k * s2t * dphi * dth) - lgm * sp * ct - p->d * dphi;
    rp[1] = -(-0.5 * k * s2t * dphi * dphi) - lgm * cp * st - p->d * dth;
    for (i = 0; i < 3; ++i) {
        rt[i] += force[i] + f_env[i];
    }
    /* Schur complement of m I: S = Mpp - (mL^2/m) J^T J, diagonal since J^T J = L^2 diag(ct^2, 1) */
    jtr[0] = L * (-cp * ct * rt[1] - sp * ct * rt[2]);
    jtr[1] = L * (ct * rt[0] + sp * st * rt[1] - cp * st * rt[2]);
    ap[0] = (rp[0] - (mL / m) * jtr[0]) / (L * L * mL * (p->m_c / m) * ct * ct + p->xi * st * st);
    ap[1] = (rp[1] - (mL / m) * jtr[1]) / (L * L * mL * (p->m_c / m));
    ja[0] = L * (ct * ap[1]);
    ja[1] = L * (-cp * ct * ap[0] + sp * st * ap[1]);
    ja[2] = L * (-sp * ct * ap[0] - cp * st * ap[1]);
    for (i = 0; i < 5; ++i) {
        ds[i] = s[5 + i];
    }
    for (i = 0; i < 3; ++i) {
        ds[5 + i] = (rt[i] - mL * ja[i]) / m;
    }
    ds[8] = ap[0];
    ds[9] = ap[1];
}

static void linear(const pg_plant_t *p, const double *s, const double *force,
                   const double *f_env, double *ds)
{
    double du[3];
    int i, j;
    for (j = 0; j < 3; ++j) {
        du[j] = force[j] - p->trim[j] + f_env[j];
    }
    for (i = 0; i < 10; ++i) {
        double acc = 0.0;
        for (j = 0; j < 10; ++j) {
            acc += p->A[10 * i + j] * s[j];
        }
        for (j = 0; j < 3; ++j) {
            acc += p->B[3 * i + j] * du[j];
        }
        ds[i] = acc;
    }
}

void pg_derivative(const pg_plant_t *p, const double *s, const double *force,
                   const double *f_env, double *ds)
{
    if (p->kind == 0) {
        nonlinear(p, s, force, f_env, ds);
    } else {
        linear(p, s, force, f_env, ds);
    }
}

void pg_rk4(const pg_plant_t *p, double *s, const double *force, const double *f_env,
            double h, int nsub)
{
    double k1[10], k2[10], k3[10], k4[10], tmp[10];
    int n, i;
    for (n = 0; n < nsub; ++n) {
        pg_derivative(p, s, force, f_env, k1);
        for (i = 0; i < 10; ++i) tmp[i] = s[i] + 0.5 * h * k1[i];
        pg_derivative(p, tmp, force, f_env, k2);
        for (i = 0; i < 10; ++i) tmp[i] = s[i] + 0.5 * h * k2[i];
        pg_derivative(p, tmp, force, f_env, k3);
        for (i = 0; i < 10; ++i) tmp[i] = s[i] + h * k3[i];
        pg_derivative(p, tmp, force, f_env, k4);
        for (i = 0; i < 10; ++i) {
            s[i] += (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
}

/* n controller periods. Row k of xs/es/us/st: plant state at k dt (before the
 * period), the error fed to the controller, its force (held until (k+1) dt)
 * and its status (>= 0, recorded: saturation and the like are information).
 * vbuf holds the last `delay` true velocities, oldest first (in/out).
 * Returns the number of periods completed. *status is 0, or -1 when the plant
 * state stops being finite, or the controller's negative return (a failed
 * callback), which stops the run. */
int pg_run(const pg_plant_t *p, pg_ctrl_fn ctrl, void *ctx, double *s, double *vbuf,
           int delay, int n, int nsub, double dt, const double *r, const double *f_env,
           const double *noise, double *xs, double *es, double *us, int *st, int *status)
{
    const double h = dt / (double)nsub;
    int k, i;
    *status = 0;
    for (k = 0; k < n; ++k) {
        double meas[3], e[3], u[3];
        int code;
        if (delay > 0) {
            for (i = 0; i < 3; ++i) meas[i] = vbuf[i];
            memmove(vbuf, vbuf + 3, sizeof(double) * 3u * (size_t)(delay - 1));
            for (i = 0; i < 3; ++i) vbuf[3 * (delay - 1) + i] = s[5 + i];
        } else {
            for (i = 0; i < 3; ++i) meas[i] = s[5 + i];
        }
        for (i = 0; i < 3; ++i) {
            e[i] = r[3 * k + i] - (meas[i] + noise[3 * k + i]);
            es[3 * k + i] = e[i];
        }
        for (i = 0; i < 10; ++i) xs[10 * k + i] = s[i];
        code = ctrl(ctx, e, u);
        if (code < 0) {
            *status = code;
            return k;
        }
        st[k] = code;
        for (i = 0; i < 3; ++i) us[3 * k + i] = u[i];
        pg_rk4(p, s, u, f_env + 3 * k, h, nsub);
        for (i = 0; i < 10; ++i) {
            if (!isfinite(s[i])) {
                *status = -1;
                return k + 1;
            }
        }
    }
    return n;
}
"""

# Per-controller adapter: e double -> float32, NAME_step, u float32 -> double.
_ADAPTER_DECLS = """\
typedef struct {
    uintptr_t step;    /* address of NAME_step */
    uintptr_t state;   /* address of a NAME_state_t */
} pg_f32_ctx_t;
int pg_f32_ctrl(void *ctx, const double *e, double *u);
"""

_ADAPTER = r"""
#include <stdint.h>
#include "{name}.h"
#include "pg_adapter.h"

typedef {name}_status_t (*pg_step_fn)({name}_state_t *s, const float *e, float *u);

int pg_f32_ctrl(void *ctx, const double *e, double *u)
{{
    const pg_f32_ctx_t *c = (const pg_f32_ctx_t *)ctx;
    pg_step_fn step = (pg_step_fn)c->step;
    float ef[{NAME}_NE], uf[{NAME}_NU];
    int i, status;
    for (i = 0; i < {NAME}_NE; ++i) ef[i] = (float)e[i];
    status = (int)step(({name}_state_t *)c->state, ef, uf);
    for (i = 0; i < {NAME}_NU; ++i) u[i] = (double)uf[i];
    return status;
}}
"""

_PY_CALLBACK = 'extern "Python" int pg_py_ctrl(void *ctx, const double *e, double *u);\n'


@dataclass
class PlantModule:
    """A loaded plant library; ``has_f32_adapter`` when built against a controller header."""

    ffi: Any
    lib: Any
    has_f32_adapter: bool
    controller_name: str | None


_LOADED: dict[str, PlantModule] = {}
_LOCK = threading.Lock()


def load_plant_module(header: str | None = None, name: str | None = None) -> PlantModule:
    """Build (or reuse) the plant library, optionally with the float32 adapter.

    Parameters
    ----------
    header : str, optional
        Text of the generated ``NAME.h``. When given, the module contains
        ``pg_f32_ctrl`` compiled against it, so C controllers built from that
        header can run inside the C loop.
    name : str, optional
        The controller's C name prefix (required with ``header``).

    Returns
    -------
    PlantModule
    """
    import cffi

    if (header is None) != (name is None):
        raise BuildError("load_plant_module: give both header and name, or neither")
    parts = [_HEADER, _CORE, _PY_CALLBACK, " ".join(HOST_CFLAGS), sys.version, cffi.__version__]
    if header is not None:
        parts += [header, _ADAPTER_DECLS, _ADAPTER.format(name=name, NAME=name.upper())]
    key = hashlib.sha256("\0".join(parts).encode()).hexdigest()[:20]
    with _LOCK:
        if key in _LOADED:
            return _LOADED[key]
        files = {"pg_plant.h": _HEADER, "pg_plant.c": _CORE}
        strict = ["pg_plant.c"]
        cdef = _DECLS + _PY_CALLBACK
        prelude = '#include "pg_plant.h"\n'
        if header is not None:
            files[f"{name}.h"] = header
            files["pg_adapter.h"] = "#include <stdint.h>\n" + _ADAPTER_DECLS
            files["pg_adapter.c"] = _ADAPTER.format(name=name, NAME=name.upper())
            strict.append("pg_adapter.c")
            cdef += _ADAPTER_DECLS
            prelude += '#include "pg_adapter.h"\n'
        module = compile_cached(
            f"_pygen_plant_{key}", cdef, prelude, files=files, strict_sources=strict, libraries=["m"]
        )
        ffi, lib = module.ffi, module.lib

        @ffi.def_extern(name="pg_py_ctrl")
        def _callback(ctx, e, u):
            return ffi.from_handle(ctx)(e, u)

        loaded = PlantModule(ffi=ffi, lib=lib, has_f32_adapter=header is not None, controller_name=name)
        _LOADED[key] = loaded
        return loaded


@dataclass(frozen=True)
class FastPlant:
    """A plant the C library can integrate: the Kane model or a linear 10-state model.

    Use :func:`nonlinear_plant` or :func:`linear_plant` to make one.
    """

    kind: str
    params: PlantParams
    A: np.ndarray | None = None  # 10 x 10 (linear only)
    B: np.ndarray | None = None  # 10 x 3
    trim: np.ndarray | None = None  # 3

    def struct(self, module: PlantModule):
        """A ``pg_plant_t *`` for ``module`` describing this plant."""
        ffi = module.ffi
        s = ffi.new("pg_plant_t *")
        s.kind = PLANT_KINDS.index(self.kind)
        p = self.params
        s.m_c, s.m_L, s.L, s.g, s.d, s.xi = p.m_c, p.m_L, p.L, p.g, p.d, p.xi
        if self.kind == "linear":
            s.A = [float(v) for v in self.A.ravel()]
            s.B = [float(v) for v in self.B.ravel()]
            s.trim = [float(v) for v in self.trim]
        return s

    def derivative(self, state, force, f_env=None, module: PlantModule | None = None) -> np.ndarray:
        """``ds/dt`` at ``state`` (10) for total force ``force`` (3, NED) and ``f_env``."""
        module = module or load_plant_module()
        ffi = module.ffi
        s = np.ascontiguousarray(state, dtype=np.float64)
        f = np.ascontiguousarray(force, dtype=np.float64)
        fe = np.zeros(3) if f_env is None else np.ascontiguousarray(f_env, dtype=np.float64)
        out = np.empty(10)
        module.lib.pg_derivative(
            self.struct(module), ffi.from_buffer("double[]", s), ffi.from_buffer("double[]", f),
            ffi.from_buffer("double[]", fe), ffi.from_buffer("double[]", out),
        )
        return out

    def rk4(self, state, force, h: float, nsub: int = 1, f_env=None, module: PlantModule | None = None) -> np.ndarray:
        """``nsub`` RK4 steps of size ``h`` from ``state`` with ``force`` and ``f_env`` held."""
        module = module or load_plant_module()
        ffi = module.ffi
        s = np.array(state, dtype=np.float64)
        f = np.ascontiguousarray(force, dtype=np.float64)
        fe = np.zeros(3) if f_env is None else np.ascontiguousarray(f_env, dtype=np.float64)
        module.lib.pg_rk4(
            self.struct(module), ffi.from_buffer("double[]", s), ffi.from_buffer("double[]", f),
            ffi.from_buffer("double[]", fe), float(h), int(nsub),
        )
        return s


def nonlinear_plant(params: PlantParams) -> FastPlant:
    """The corrected Kane model of :mod:`pygen.core.model`."""
    return FastPlant(kind="nonlinear", params=params)


def linear_plant(plant: LinearPlant, params: PlantParams) -> FastPlant:
    """The 7-state hover model as a 10-state one (positions integrate velocities).

    The 7 states ``[phi, theta, vx, vy, vz, dphi, dtheta]`` sit at indices 3..9
    of the 10-state vector; the force input is ``F - trim + f_e``.
    """
    if plant.A.shape != (7, 7) or plant.B.shape != (7, 3):
        raise BuildError(f"linear plant: expected a 7-state, 3-input model, got A {plant.A.shape}")
    A = np.zeros((10, 10))
    A[0:3, 5:8] = np.eye(3)
    A[3:, 3:] = plant.A
    B = np.zeros((10, 3))
    B[3:, :] = plant.B
    return FastPlant(kind="linear", params=params, A=A, B=B, trim=np.asarray(plant.trim_force, dtype=float))
