"""The ``warp`` rollout backend: every candidate a world of MuJoCo Warp (``mujoco_warp``).

MuJoCo Warp runs MuJoCo's pipeline as Warp kernels over a batch of worlds, on a CUDA GPU or, more
slowly, on Warp's CPU device. This backend simulates the same model as the C backend (the scene
with ``Simulator.model_c``'s six contact sensors, every contact simulated: no pruned physics model
as MJX's) under the same control (``Simulator.tick_controls``, the tracked joints interpolated
between ticks at the physics rate) and measures what the C backend measures, on the device, at
every control tick:

- before the tick's first physics step (the state at time ``k / rate``): the tracking error of the
  planning joints, their positions at the closing tick, the carried object's uprightness;
- after it (its sensors are those of the state at ``k / rate``): the disallowed-contact flags of
  the four classes from the six contact counts, the C backend's rule, and at each class's first
  flag the positions, from which the deepest contact's geom pair is found afterwards in MuJoCo C.

The final state gives the objects' poses. Only these small accumulators come back to the host,
and ``rollout.judge`` turns them into verdicts as for the other backends. Warp computes in
float32 (the C backend in float64). A world whose contact or constraint buffers overflow is
reported as not finite (not executable). On a CUDA device each tick (its physics steps and
measurements) is captured once as a CUDA graph and replayed.

Needs the optional ``warp`` extra (``pip install -e ".[warp]"``: ``mujoco-warp``, ``warp-lang``).
"""

import contextlib
import functools
import io
import time

import mujoco
import numpy as np

from .errors import ConfigurationError

NUM_CLASSES = 4
"""``rollout.CATEGORIES``: robot, object-scene, object-pick-support, object-place-support."""
CONTACTS_PER_WORLD = 96
"""Contact buffer per world (MuJoCo Warp shares one buffer of this times the worlds). A world
that overflows it, or its constraint rows, is reported not finite, so not executable: no
executable candidate is made up, at worst one is lost (``tests/test_rollout_warp.py`` asserts
that its candidates stay finite)."""
ROWS_PER_CONTACT = 6  # constraint rows: condim up to 6 with elliptic cones, plus the equalities


@functools.cache
def _modules():
    """``warp`` and ``mujoco_warp``, imported once and quietly (Warp prints on initialising)."""
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            import mujoco_warp
            import warp

            warp.config.log_level = warp.LOG_WARNING  # not every kernel module's load time
            warp.init()
    except ImportError as e:
        raise ConfigurationError(
            f"the warp rollout backend needs MuJoCo Warp ({e}); install the extra: "
            'pip install -e ".[warp]" (or choose the backend c or mjx)'
        ) from e
    return warp, mujoco_warp, _kernels(warp)


def _kernels(wp):
    """The backend's Warp kernels (defined once Warp is imported)."""

    @wp.kernel
    def set_ctrl(
        tick: wp.array(dtype=wp.int32),
        frac: wp.float32,
        tick_ctrl: wp.array3d(dtype=wp.float32),
        interpolated: wp.array(dtype=wp.int32),
        ctrl: wp.array2d(dtype=wp.float32),
    ):
        b, u = wp.tid()
        k = tick[0]
        nxt = wp.min(k + 1, tick_ctrl.shape[1] - 1)
        c0 = tick_ctrl[b, k, u]
        if interpolated[u] != 0:
            ctrl[b, u] = c0 + frac * (tick_ctrl[b, nxt, u] - c0)
        else:
            ctrl[b, u] = c0

    @wp.kernel
    def observe_state(
        tick: wp.array(dtype=wp.int32),
        qpos: wp.array2d(dtype=wp.float32),
        q_adr: wp.array(dtype=wp.int32),
        q_ref: wp.array3d(dtype=wp.float32),
        close_tick: wp.array(dtype=wp.int32),
        end_tick: wp.array(dtype=wp.int32),
        obj_quat_adr: wp.int32,
        up_local: wp.vec3,
        track: wp.array2d(dtype=wp.float32),
        q_close: wp.array2d(dtype=wp.float32),
        carry_up_z: wp.array(dtype=wp.float32),
        qpos_tick: wp.array2d(dtype=wp.float32),
    ):
        b = wp.tid()
        k = tick[0]
        for i in range(qpos.shape[1]):
            qpos_tick[b, i] = qpos[b, i]
        close = wp.clamp(close_tick[b], 0, q_ref.shape[1] - 1)
        for j in range(q_adr.shape[0]):
            q = qpos[b, q_adr[j]]
            if k <= end_tick[b]:
                track[b, j] = wp.max(track[b, j], wp.abs(q - q_ref[b, k, j]))
            if k == close:
                q_close[b, j] = q
        if k >= close_tick[b] and k <= end_tick[b]:
            w = qpos[b, obj_quat_adr]
            x = qpos[b, obj_quat_adr + 1]
            y = qpos[b, obj_quat_adr + 2]
            z = qpos[b, obj_quat_adr + 3]
            up_z = (
                2.0 * (x * z - w * y) * up_local[0]
                + 2.0 * (y * z + w * x) * up_local[1]
                + (1.0 - 2.0 * (x * x + y * y)) * up_local[2]
            )
            carry_up_z[b] = wp.min(carry_up_z[b], up_z)

    # the C backend's rule (``Simulator._c_categories`` on the six sensor counts), per tick
    @wp.kernel
    def observe_contacts(
        tick: wp.array(dtype=wp.int32),
        sensordata: wp.array2d(dtype=wp.float32),
        sensor_offset: wp.int32,
        pick_from: wp.array(dtype=wp.int32),
        place_until: wp.array(dtype=wp.int32),
        end_tick: wp.array(dtype=wp.int32),
        qpos_tick: wp.array2d(dtype=wp.float32),
        first: wp.array2d(dtype=wp.int32),
        first_qpos: wp.array3d(dtype=wp.float32),
    ):
        b = wp.tid()
        k = tick[0]
        s0 = sensordata[b, sensor_offset + 0]
        s1 = sensordata[b, sensor_offset + 1]
        s2 = sensordata[b, sensor_offset + 2]
        s3 = sensordata[b, sensor_offset + 3]
        s4 = sensordata[b, sensor_offset + 4]
        s5 = sensordata[b, sensor_offset + 5]
        active = k <= end_tick[b]
        for c in range(4):
            flag = False
            if c == 0:
                flag = s0 - s1 > 0.5
            elif c == 1:
                flag = s2 - s3 - s4 - s5 > 0.5
            elif c == 2:
                flag = s4 > 0.5 and k >= pick_from[b] and active
            else:
                flag = s5 > 0.5 and k < place_until[b] and active
            if flag and first[b, c] < 0:
                first[b, c] = k
                for i in range(qpos_tick.shape[1]):
                    first_qpos[b, c, i] = qpos_tick[b, i]

    @wp.kernel
    def advance(tick: wp.array(dtype=wp.int32)):
        tick[0] = tick[0] + 1

    return {
        "set_ctrl": set_ctrl,
        "observe_state": observe_state,
        "observe_contacts": observe_contacts,
        "advance": advance,
    }


def rollout_warp(sim, ex, device: str | None = None) -> dict:
    """Simulate ``ex`` (an ``Execution``) with MuJoCo Warp; the fields of a ``rollout.Summary``.

    Args:
        sim: the ``rollout.Simulator`` of the scene.
        ex: the candidates' timed executions.
        device: Warp's device (``cuda:0``, ``cpu``; default: Warp's preferred, a CUDA GPU
            where there is one).
    """
    wp, mjw, k = _modules()
    model = sim.model_c
    sub = sim.substeps_for(ex.rate)
    num, ticks = ex.num_candidates, ex.num_ticks
    state0 = sim.start_state()
    data0 = mujoco.MjData(model)
    mujoco.mj_setState(model, data0, state0, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    mujoco.mj_forward(model, data0)
    tick_ctrl = sim.tick_controls(ex)
    f32, i32 = np.float32, np.int32
    dev = wp.get_device(device) if device is not None else wp.get_preferred_device()
    start = time.perf_counter()
    with wp.ScopedDevice(dev):
        m = mjw.put_model(model)
        d = mjw.put_data(
            model,
            data0,
            nworld=num,
            nconmax=CONTACTS_PER_WORLD,
            njmax=CONTACTS_PER_WORLD * ROWS_PER_CONTACT,
        )

        def arr(x, dtype):
            return wp.array(np.ascontiguousarray(x, dtype=dtype), dtype=wp.dtype_from_numpy(dtype))

        # the support windows in ticks, as the C backend compares the tick times (float64):
        # pick-support contact is disallowed from the first tick after ``pick_support_until``,
        # place-support contact before the first tick at ``place_support_from``
        times = np.arange(ticks) / ex.rate
        pick_from = np.searchsorted(times, np.asarray(ex.pick_support_until), side="right")
        place_until = np.searchsorted(times, np.asarray(ex.place_support_from), side="left")

        tick = wp.zeros(1, dtype=wp.int32)
        inputs = {
            "tick_ctrl": arr(tick_ctrl, f32),
            "interpolated": arr(sim.interpolated, i32),
            "q_adr": arr(sim.q_adr, i32),
            "q_ref": arr(ex.q_ref, f32),
            "close_tick": arr(ex.close_tick, i32),
            "end_tick": arr(ex.end_tick, i32),
            "pick_from": arr(pick_from, i32),
            "place_until": arr(place_until, i32),
        }
        nq = model.nq
        track = wp.zeros((num, len(sim.q_adr)), dtype=wp.float32)
        q_close = wp.zeros((num, len(sim.q_adr)), dtype=wp.float32)
        carry_up_z = wp.ones(num, dtype=wp.float32)
        qpos_tick = wp.zeros((num, nq), dtype=wp.float32)
        first = wp.full((num, NUM_CLASSES), -1, dtype=wp.int32)
        first_qpos = wp.zeros((num, NUM_CLASSES, nq), dtype=wp.float32)
        up_local = wp.vec3(*(float(v) for v in sim.up_local))

        def one_tick():
            wp.launch(
                k["observe_state"],
                dim=num,
                inputs=[
                    tick,
                    d.qpos,
                    inputs["q_adr"],
                    inputs["q_ref"],
                    inputs["close_tick"],
                    inputs["end_tick"],
                    sim.obj_qadr + 3,
                    up_local,
                ],
                outputs=[track, q_close, carry_up_z, qpos_tick],
            )
            for j in range(sub):
                wp.launch(
                    k["set_ctrl"],
                    dim=(num, model.nu),
                    inputs=[tick, j / sub, inputs["tick_ctrl"], inputs["interpolated"]],
                    outputs=[d.ctrl],
                )
                mjw.step(m, d)
                if j == 0:
                    wp.launch(
                        k["observe_contacts"],
                        dim=num,
                        inputs=[
                            tick,
                            d.sensordata,
                            sim.sensor_offset,
                            inputs["pick_from"],
                            inputs["place_until"],
                            inputs["end_tick"],
                            qpos_tick,
                        ],
                        outputs=[first, first_qpos],
                    )
            wp.launch(k["advance"], dim=1, inputs=[tick])

        if dev.is_cuda:
            with wp.ScopedCapture() as capture:
                one_tick()
            tick.zero_()  # a capture records the launches, it does not run them: kept explicit
            for _ in range(ticks):
                wp.capture_launch(capture.graph)
        else:
            for _ in range(ticks):
                one_tick()
        wp.synchronize()
        final_qpos = d.qpos.numpy().astype(float)
        final_qvel = d.qvel.numpy().astype(float)
        overflow = d.overflow.numpy()
        firsts = first.numpy().astype(np.int64)
        first_q = first_qpos.numpy().astype(float)
        out = {
            "tracking_error": track.numpy().astype(float),
            "q_close": q_close.numpy().astype(float),
            "carry_up_z": carry_up_z.numpy().astype(float),
        }
    wall = time.perf_counter() - start
    capacity = int(
        mjw.OverflowType.NEFC | mjw.OverflowType.NJMAX_NNZ | mjw.OverflowType.BROADPHASE
        | mjw.OverflowType.NARROWPHASE
    )  # fmt: skip
    out["finite"] = (
        np.all(np.isfinite(final_qpos), axis=1)
        & np.all(np.isfinite(final_qvel), axis=1)
        & ((overflow & capacity) == 0)
    )
    out["object_qpos"] = final_qpos[:, sim.obj_qadr : sim.obj_qadr + 7]
    out["object_qvel"] = final_qvel[:, sim.obj_vadr : sim.obj_vadr + 6]
    others = [final_qpos[:, a : a + 7] for a in sim.others_qadr]
    out["others_qpos"] = np.stack(others, axis=1) if others else np.zeros((num, 0, 7))
    out["first_contact_tick"] = firsts
    pairs = np.full((num, NUM_CLASSES, 2), -1, dtype=np.int64)
    for b, c in zip(*np.nonzero(firsts >= 0), strict=True):
        state = state0.copy()
        state[sim.qpos_offset : sim.qpos_offset + nq] = first_q[b, c]
        pairs[b, c] = sim.deepest_contacts(data0, state)[c]
    out["contact_geoms"] = pairs
    return {"backend": "warp", "wall_time_s": wall, "steps": num * ticks * sub, **out}
