"""Feasibility probe: how fast is one XLA-fused episode-step on this CPU?

Run: ``XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
taskset -c 0 python benchmarks/xla_step.py`` in an environment with ``jax[cpu]``.

A simplified AACAS step for one pursuer (variant both, V1 laws, unbounded turn rate),
written with ``jax.numpy`` and run as ``jit(lax.scan)`` over 200 lockstep steps, with
no compaction of finished episodes. It measures what an optional JAX path could
gain on a CPU core before any of it is built; it is not part of ``aacas``.
"""

import math
import time

import jax
import jax.numpy as jnp
from jax import lax

jax.config.update("jax_enable_x64", True)
PI = math.pi
TWO = 2 * PI


def wrap(a):
    r = a + PI
    r = jnp.where(r < 0, r + TWO, jnp.where(r >= TWO, r - TWO, r))
    return r - PI


def step(carry, _):
    (ex, ey, eth, ec, es, px, py, pth, pc, ps, w, last, t, gx, gy) = carry
    ev = 4.0
    pv = 4.0
    dt = 0.01
    dgx = gx - ex
    dgy = gy - ey
    dg = jnp.sqrt(dgx * dgx + dgy * dgy)
    ux = dgx / dg
    uy = dgy / dg
    rx = ex - px
    ry = ey - py
    d2 = rx * rx + ry * ry
    d = jnp.sqrt(d2)
    forward = -(rx * ux + ry * uy)
    r = jnp.maximum(5.0, 1.0 * (ev + pv))
    close = (forward > -1.5) & (d < r)
    decide = close & (t - last > 0.1)
    vx = pv * pc
    vy = pv * ps
    lateral = -(rx * uy - ry * ux)
    vf = vx * ux + vy * uy
    vl = vx * uy - vy * ux
    lp = lateral + 1.75 * vl * (forward / (ev - vf))
    w = jnp.where(decide, jnp.where(lp >= 0, 1.0, -1.0), w)
    last = jnp.where(close, t, last)
    k = 0.0001 + 2.0 * jnp.exp(-d)
    gamma = k * (r * r - d2)
    ox = gamma * rx + w * ry
    oy = gamma * ry - w * rx
    des = jnp.arctan2(jnp.where(close, oy, dgy), jnp.where(close, ox, dgx))
    u = 2.0 * wrap(des - eth)
    ex2 = ex + ev * ec * dt
    ey2 = ey + ev * es * dt
    eth2 = wrap(eth + u * dt)
    ec2 = jnp.cos(eth2)
    es2 = jnp.sin(eth2)
    ddx = ex2 - px
    ddy = ey2 - py
    L = 0.5 * jnp.sqrt(ddx * ddx + ddy * ddy)
    ax = ex2 + L * ec2
    ay = ey2 + L * es2
    aim = jnp.arctan2(ay - py, ax - px)
    up = 2.0 * wrap(aim - pth)
    px2 = px + pv * pc * dt
    py2 = py + pv * ps * dt
    pth2 = wrap(pth + up * dt)
    pc2 = jnp.cos(pth2)
    ps2 = jnp.sin(pth2)
    return (ex2, ey2, eth2, ec2, es2, px2, py2, pth2, pc2, ps2, w, last, t + dt, gx, gy), None


@jax.jit
def run(carry):
    return lax.scan(step, carry, None, length=200)[0]


for n in (8192, 32768):
    key = jax.random.PRNGKey(0)
    z = jnp.zeros(n)
    px = jax.random.uniform(key, (n,), minval=0, maxval=20)
    py = jax.random.uniform(jax.random.PRNGKey(1), (n,), minval=-10, maxval=10)
    carry = (
        z,
        z,
        z,
        jnp.ones(n),
        z,
        px,
        py,
        jnp.full(n, PI),
        -jnp.ones(n),
        z,
        z,
        jnp.full(n, -jnp.inf),
        z,
        jnp.full(n, 20.0),
        z,
    )
    out = run(carry)
    jax.block_until_ready(out)
    best = 9e9
    for _ in range(3):
        t0 = time.perf_counter()
        out = run(carry)
        jax.block_until_ready(out)
        best = min(best, time.perf_counter() - t0)
    print(n, f"{n * 200 / best / 1e6:.1f} M episode-steps/s (1 process, lockstep, no compaction)")
