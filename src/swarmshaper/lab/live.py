"""``lab run`` without ``--emulate``: the live lab loop, on the wall clock.

The controller is the ``[controller]`` scenario behind the engine's stepper
with a :class:`~swarmshaper.lab.run.LabPlant`, as in emulation; here the
frames come from ``[camera] source`` and the robots are wherever ``[link]``
says.  The run:

1. opens the camera (a device number, a stream URL, a video file or a
   folder of images);
2. calibrates: the homography of ``[calibration] file``, or the one fitted
   to the reference markers found in the first ``[calibration] frames``
   frames;
3. waits, at most ``[camera] startup_s`` seconds, until every robot's marker
   has been seen, then starts the controller from those measured poses
   (wheels at rest) and starts the session: every robot is sent ``resume``,
   carrying this run's random nonce, until it acks one (at most 0.6 s; a
   stop latched by an earlier run is released).  Every datagram is tagged
   under ``[link] key_file``'s key (:func:`~swarmshaper.lab.run.live_key`);
4. steps at the controller's period on ``time.monotonic``: send the wheel
   commands, sleep to the next tick, take a frame, extract the poses, write
   them into the world.  A live source gives its newest frame (older
   buffered ones are dropped); a file source its next frame, one per tick.
   A step that finds the next tick already past is an overrun: it is
   counted and the schedule restarts from now, nothing sleeps a negative
   time.  Commands closer together than the link's ``rate_hz`` allows (a
   quick step after a slow one) wait for it instead of being dropped;
5. ends at the scenario's stop rule or ``t_max``, when the source runs out
   of frames, or on Ctrl-C (``end_reason``); every robot is then sent the
   emergency stop, whatever ended the run.

There is no truth to score the poses against: the summary has the
``simulate`` metrics of the measured run, the link's loss and latency,
``overruns`` and the camera's counts.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from swarmshaper.errors import InputError
from swarmshaper.lab.config import LabConfig
from swarmshaper.lab.link import session_first_seq
from swarmshaper.lab.poses import PoseTracker, calibrate, detect_markers, load_homography
from swarmshaper.lab.run import LabPlant, lab_setup, live_key

__all__ = ["Pacer", "run_live"]

#: the end reasons of a live run
END_REASONS = ("stop_rule", "t_max", "source_ended", "interrupted")

#: how long the run waits for the robots to ack the emergency stop (s)
STOP_ACK_WAIT = 0.5

#: how long a tick waits for a new frame from a live source, as a share of the period
FRAME_WAIT = 0.25


class Pacer:
    """The live plant's camera: sleep to the next tick, then take a frame.

    Parameters
    ----------
    frames
        A :class:`~swarmshaper.lab.camera.FileFrames` or
        :class:`~swarmshaper.lab.camera.LatestFrames`.
    clock, sleep
        ``time.monotonic`` and ``time.sleep`` (replaceable in tests).
    poll
        Called every ``poll_every`` s while waiting for the tick: the link
        reads the robots' acks as they come, so the round-trip latency is
        measured to a few ms, not to the control period.
    frame_wait
        At a tick with no new frame from a live source, how long to wait for
        one, as a share of the period (then the step goes on without).
    ready_at
        The link's clock time from which every robot may take its next
        command under the link's rate limit (:meth:`UdpLink.ready_at`): a send
        that would come sooner (a quick step after a slow one) waits for it,
        rather than being dropped by the link (``send_waits`` counts them).
        It is the latest robot's, so a send loop that reached the last robot
        later in the previous step than in this one cannot have it dropped.
    """

    def __init__(
        self,
        frames,
        clock=time.monotonic,
        sleep=time.sleep,
        poll=None,
        poll_every=0.005,
        frame_wait=FRAME_WAIT,
        ready_at=None,
    ) -> None:
        self.frames = frames
        self.ready_at = ready_at
        self.send_waits = 0
        self.frame_wait = float(frame_wait)
        self.clock = clock
        self.sleep = sleep
        self.poll = poll
        self.poll_every = float(poll_every)
        self.next_tick: float | None = None
        self.overruns = 0
        self.stale = 0  # ticks with no new frame from a live source
        self.ended = False
        self.steps = 0
        #: per step, the time from its tick to the next (frame, poses, control, send)
        self.busy: list[float] = []

    def start(self) -> None:
        """The schedule starts now (the first commands are being sent)."""
        self.next_tick = self.clock()

    def __call__(self, dt: float) -> np.ndarray | None:
        if self.next_tick is None:
            self.start()
        now = self.clock()
        if self.steps:
            self.busy.append(now - self.next_tick)
        self.next_tick += dt
        if now > self.next_tick:  # this step overran its period: start again from now
            self.overruns += 1
            self.next_tick = now
        else:
            self._wait(self.next_tick)
        self.steps += 1
        img = self.frames.next(self.frame_wait * dt)
        if img is None:
            if self.frames.ended:
                self.ended = True
            else:
                self.stale += 1
        return img

    def before_send(self) -> None:
        """Called by the plant just before the commands go out."""
        if self.ready_at is None:
            return
        until = self.ready_at()
        if until is not None and self.clock() < until + 1e-4:
            self.send_waits += 1
            self._wait(until + 1e-4)

    def _wait(self, until: float) -> None:
        while True:
            left = until - self.clock()
            if left <= 0:
                return
            if self.poll is None:
                self.sleep(left)
                return
            self.sleep(min(left, self.poll_every))
            self.poll()


def _calibration(cfg: LabConfig, frames, dictionary, timeout: float) -> tuple[np.ndarray, int]:
    """The homography (saved, or fitted to the first frames' reference markers)
    and the frames read for it."""
    if cfg.calibration_file is not None:
        return load_homography(cfg.calibration_file), 0
    seen: dict[int, Any] = {}
    read = 0
    for _ in range(cfg.calibration_frames):
        img = frames.next(timeout)
        if img is None:
            break
        read += 1
        for d in detect_markers(img, dictionary):
            if d.id in cfg.reference:
                seen.setdefault(d.id, d)
        if len(seen) == len(cfg.reference):
            break
    if read == 0:
        raise InputError("camera.source", f"no frame could be read within {timeout:g} s")
    return calibrate(list(seen.values()), cfg.reference), read


def _wait_for_robots(
    cfg, frames, tracker, h, dictionary, marker_of, clock
) -> tuple[dict, int, float]:
    """Every robot's measured pose once each has been seen, the frames read and
    the tracker's time then.

    A live source is given ``startup_s`` of wall time; a file source
    ``startup_s`` of its own frame time (frame k at k / fps)."""
    t0 = clock()
    wanted = set(marker_of.values())
    last: dict[int, Any] = {}
    read = 0
    t = 0.0
    while True:
        elapsed = clock() - t0 if frames.live else read / cfg.fps
        if wanted <= set(last) or elapsed >= cfg.startup_s:
            break
        img = frames.next(max(cfg.startup_s - elapsed, 0.0) if frames.live else None)
        if img is None:
            if frames.live and not frames.ended:
                continue  # the loop's time check ends the wait
            break
        read += 1
        t = clock() - t0 if frames.live else read / cfg.fps
        for p in tracker.update(detect_markers(img, dictionary), h, t):
            if p.seen and p.id in wanted:
                last[p.id] = p
    missing = sorted(u for u, m in marker_of.items() if m not in last)
    if missing:
        marks = [marker_of[u] for u in missing]
        why = "before the source ran out of frames" if frames.ended else "within"
        raise InputError(
            "camera.startup_s",
            f"robots {missing} (markers {marks}) were not seen {why}"
            + (f" {cfg.startup_s:g} s" if why == "within" else ""),
        )
    return last, read, t


def _stop_acks(link, stop_seqs, clock, sleep, timeout: float = STOP_ACK_WAIT) -> list[int]:
    """Read acks for up to ``timeout`` s after the emergency stop (until every
    stop message is acked): the robots that acked at least one."""
    waiting = {(r, q) for r, qs in stop_seqs.items() for q in qs}
    acked: set[int] = set()
    end = clock() + timeout
    while True:
        for msg in link.poll():
            if (msg.robot, msg.seq) in waiting:
                waiting.discard((msg.robot, msg.seq))
                acked.add(msg.robot)
        if not waiting or clock() >= end:
            return sorted(acked)
        sleep(0.005)


def run_live(
    cfg: LabConfig,
    progress=None,
    *,
    source=None,
    clock=time.monotonic,
    sleep=time.sleep,
    key: bytes | None = None,
    insecure_loopback: bool = False,
) -> Any:
    """A live lab run of the ``[controller]`` scenario (module docstring).

    Parameters
    ----------
    cfg
        The lab.
    progress
        The engine's progress callback.
    source
        A frame source instead of ``[camera] source`` (tests).
    clock, sleep
        The wall clock and its sleep.
    key
        The link's key; None: ``[link] key_file``'s (:func:`~swarmshaper.lab.run.live_key`).
    insecure_loopback
        Without ``key_file``, run robots that are all on loopback with the
        key ``lab emulate`` wrote beside the lab file.

    Returns
    -------
    RunResult
        The ``simulate`` metrics plus ``link``, ``camera``, ``overruns``,
        ``step_busy_ms``, ``end_reason``, ``stop_acked`` (the robots that
        acked the emergency stop), ``resume_acked`` (those that acked the
        session start), ``start_poses``, ``wall_time_s`` and ``emulated``
        (false); the recording holds the measured poses.
    """
    from swarmshaper.build import build_simulation
    from swarmshaper.lab.camera import open_source
    from swarmshaper.runner import result_of

    setup = lab_setup(cfg)
    sc, marker_of, dictionary = setup.scenario, setup.marker_of, setup.dictionary
    robots = sorted(marker_of)
    key = live_key(cfg, setup, insecure_loopback) if key is None else key
    link = None
    stopped = False
    frames = source if source is not None else open_source(cfg.source_path())
    try:
        # numbered from the wall clock: robots that saw an earlier run accept this one
        link = setup.command_link(clock, key, first_seq=session_first_seq())
        first_wait = max(cfg.startup_s, 1.0)
        h, cal_frames = _calibration(cfg, frames, dictionary, first_wait)
        reference = set(cfg.reference or ())
        tracker = PoseTracker(cfg.lost_after, set(marker_of.values()), reference)
        last, startup_frames, t_seen = _wait_for_robots(
            cfg, frames, tracker, h, dictionary, marker_of, clock
        )
        pacer = Pacer(frames, clock, sleep, poll=link.poll, ready_at=link.ready_at)
        t0 = clock()  # the poses' time stamps go on from the start-up's
        plant = LabPlant(
            link, pacer, h, tracker, marker_of, dictionary, clock=lambda: t_seen + clock() - t0
        )
        # start from the measured poses, wheels at rest, not from the scenario's start:
        # the team's uids are 0..N-1 in order (the objective's extra roles first)
        uid = range(sc.n_robots + sc.objective.extra_robots)
        start = np.array([[last[marker_of[u]].x, last[marker_of[u]].y] for u in uid])
        heading = np.array([last[marker_of[u]].heading for u in uid])
        sim = build_simulation(sc, plant=plant, team_start=start, team_headings=heading)
        # the session start: resume, with this run's nonce, until acked (5 ms reads)
        resume_acked = link.start_session(robots, lambda: sleep(0.005), rounds=6, polls=20)
        t_max = sim.stop_params.t_max
        wall0 = clock()
        pacer.start()
        end_reason = None
        try:
            while not sim.done:
                sim.step()
                if pacer.ended:
                    end_reason = "source_ended"
                    break
                if progress is not None and sim.step_index % 100 == 0:
                    progress("run", sim.t, t_max)
        except KeyboardInterrupt:
            end_reason = "interrupted"
        stop_seqs = link.emergency_stop(robots)
        stopped = True
        wall = clock() - wall0
        if end_reason is None:
            end_reason = "stop_rule" if sim.rule_holds() else "t_max"
        stop_acked = _stop_acks(link, stop_seqs, clock, sleep)
        result = result_of(sc, sim, sim.output())
        m = result.metrics
        m["link"] = link.stats.summary()
        m["camera"] = {
            "live": bool(frames.live),
            "calibration": "file" if cfg.calibration_file is not None else "reference",
            "calibration_frames": cal_frames,
            "startup_frames": startup_frames,
            "frames": int(frames.count) - cal_frames - startup_frames,
            "stale_ticks": pacer.stale,
            "frames_dropped": int(getattr(frames, "dropped", 0)),
            "robot_frames_unseen": plant.unseen,
        }
        m["stop_acked"] = stop_acked
        m["resume_acked"] = resume_acked
        m["overruns"] = pacer.overruns
        m["send_waits"] = pacer.send_waits
        busy = np.array(pacer.busy) if pacer.busy else np.zeros(1)
        m["step_busy_ms"] = {
            "median": round(1e3 * float(np.median(busy)), 3),
            "max": round(1e3 * float(busy.max()), 3),
        }
        m["end_reason"] = end_reason
        m["start_poses"] = np.round(np.column_stack([start, heading]), 6).tolist()
        m["wall_time_s"] = round(wall, 3)
        m["emulated"] = False
        return result
    finally:
        if link is not None:
            if not stopped:
                link.emergency_stop(robots)
            link.close()
        frames.close()
