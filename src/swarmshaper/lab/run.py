"""``lab run``: camera -> poses -> plant -> stepper -> brains -> safety -> UDP commands.

The lab is a :class:`~swarmshaper.engine.plant.Plant` behind the engine's
own stepper, so the controller is the scenario file's, unchanged: the same
brains and safety stages run on measured poses as in simulation.  Each step
:class:`LabPlant` sends every robot its wheel command over UDP
(:class:`~swarmshaper.lab.link.CommandLink`), lets one control period pass,
takes a camera frame, extracts the poses
(:mod:`swarmshaper.lab.poses`) and writes them into the world the brains'
sensors read.  A robot not seen keeps its last measured pose.

With ``--emulate`` (:mod:`swarmshaper.lab.emulator`) the robots and the
camera are emulated on this machine; the emulator's true poses score the
measured ones.  The link's key is then a fresh one held in memory; a live
run and ``lab emulate`` take theirs from ``[link] key_file``
(:func:`live_key`, :func:`emulator_key`).  The run ends with the stop rule of the controller's
scenario, or its ``t_max``; every robot is then sent the emergency stop.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import Field

from swarmshaper.errors import InputError
from swarmshaper.lab.config import LabConfig, aruco_dictionary
from swarmshaper.lab.poses import PoseTracker, calibrate, detect_markers
from swarmshaper.options import NonNegative, Positive, StrictModel, validate_options

__all__ = [
    "EmulatorModel",
    "LabPlant",
    "LabSetup",
    "LinkModel",
    "emulated_lab",
    "emulator_key",
    "lab_setup",
    "ipv4_host",
    "live_key",
    "robot_addresses",
    "run_emulated",
]


class LinkModel(StrictModel):
    address: str = "127.0.0.1"
    port_base: Annotated[int, Field(ge=1024, le=65000)] = 47000
    #: robot uid -> "host:port", for robots not at address:port_base + uid
    robots: dict[str, str] | None = None
    #: at most 1 kHz, so that sessions numbered by the clock never overlap
    rate_hz: Annotated[Positive, Field(le=1000.0)] = 50.0
    watchdog_s: Positive = 0.5
    max_speed: Positive | None = None
    #: the key shared with the robots: a file of hex, mode 0600 (relative to LAB.toml)
    key_file: str | None = None


def ipv4_host(host: str, field: str) -> str:
    """A robot's host as the IPv4 address the link sends to.

    A dotted quad is taken as it is; a host name is resolved, once, to its
    first IPv4 address.  IPv6 addresses are refused: the link's socket and
    the robots' firmware (``docs/robot_loop.ino``) speak IPv4 only.

    Raises
    ------
    InputError
        For ``field``: an IPv6 address, a malformed address, or a name that
        does not resolve to an IPv4 address.
    """
    import ipaddress
    import socket

    if not host or not host.isprintable() or host != host.strip():
        raise InputError(field, f"{host!r} is not a host name or an IPv4 address")
    if ":" in host or host.startswith("["):
        raise InputError(
            field,
            f"{host!r} is an IPv6 address: the link speaks IPv4 only (give the robot's "
            "IPv4 address, e.g. 192.168.1.20)",
        )
    if all(c.isdigit() or c == "." for c in host):  # no "1.2.3" for 1.2.0.3, no 300.1.1.1
        try:
            return str(ipaddress.IPv4Address(host))
        except ValueError:
            raise InputError(field, f"{host!r} is not an IPv4 address (a.b.c.d)") from None
    try:
        infos = socket.getaddrinfo(host, None, socket.AF_INET, socket.SOCK_DGRAM)
    except (OSError, UnicodeError) as e:  # gaierror, or a label IDNA cannot encode
        why = getattr(e, "strerror", None) or str(e) or type(e).__name__
        raise InputError(
            field, f"the host {host!r} does not resolve to an IPv4 address ({why})"
        ) from None
    if not infos:
        raise InputError(field, f"the host {host!r} does not resolve to an IPv4 address")
    return str(infos[0][4][0])


def robot_addresses(link: LinkModel) -> dict[int, tuple[str, int]]:
    """``[link] robots = { 0 = "192.168.1.20:47000", ... }`` checked and parsed, each
    host resolved to its IPv4 address (:func:`ipv4_host`)."""
    out: dict[int, tuple[str, int]] = {}
    for key, value in (link.robots or {}).items():
        field = f"link.robots.{key}"
        if not (key.isascii() and key.isdigit()) or len(key) > 6:
            raise InputError(field, f"{key!r} is not a robot uid (a whole number)")
        host, sep, port = value.rpartition(":")
        if host.startswith("[") or host.count(":"):  # [::1]:47000, fe80::1:47000
            ipv4_host(host, field)  # refused, saying why
        ok = port.isascii() and port.isdigit() and len(port) <= 5
        if not sep or not host or not ok or not 1 <= int(port) <= 65535:
            raise InputError(field, f"{value!r} is not host:port")
        if int(key) in out:
            raise InputError(field, f"robot {int(key)} is given twice")
        out[int(key)] = (ipv4_host(host, field), int(port))
    return out


class ControllerModel(StrictModel):
    scenario: str


class EmulatorModel(StrictModel):
    width: Annotated[int, Field(ge=160, le=4096)] = 1280
    height: Annotated[int, Field(ge=120, le=4096)] = 960
    px_per_m: Positive = 560.0
    noise: NonNegative = 2.0
    blur: NonNegative = 0.8
    k1: float = Field(0.0, ge=-0.5, le=0.5)
    latency_s: NonNegative = 0.0
    loss: float = Field(0.0, ge=0.0, lt=1.0)
    dead_zone: NonNegative = 0.0
    seed: Annotated[int, Field(ge=0)] = 0


@dataclass
class PoseErrors:
    """Measured against true poses, over every robot and step."""

    sq_sum: float = 0.0
    count: int = 0
    max_pos: float = 0.0
    max_heading: float = 0.0
    unseen: int = 0

    def add(self, measured: np.ndarray, true: np.ndarray, seen: np.ndarray) -> None:
        m = seen
        if m.any():
            d = np.hypot(*(measured[m, :2] - true[m, :2]).T)
            h = np.abs((measured[m, 2] - true[m, 2] + np.pi) % (2 * np.pi) - np.pi)
            self.sq_sum += float((d * d).sum())
            self.count += int(m.sum())
            self.max_pos = max(self.max_pos, float(d.max()))
            self.max_heading = max(self.max_heading, float(h.max()))
        self.unseen += int((~m).sum())

    def summary(self) -> dict:
        rms = float(np.sqrt(self.sq_sum / self.count)) if self.count else None
        return {
            "pose_error_rms_m": None if rms is None else round(rms, 6),
            "pose_error_max_m": round(self.max_pos, 6),
            "heading_error_max_deg": round(float(np.degrees(self.max_heading)), 4),
            "robot_frames_unseen": self.unseen,
        }


class LabPlant:
    """The lab as the engine's plant (module docstring).

    Parameters
    ----------
    link
        The command link; robot ``uid`` is link robot ``uid``.
    camera
        ``camera(dt) -> frame``: the frame once one control period has passed
        (None: no new frame; every robot keeps its last pose, unseen).  Its
        ``before_send()``, if it has one, is called before the commands go out.
    homography
        Pixel -> world.
    tracker
        The pose tracker.
    marker_of
        Robot uid -> marker id.
    dictionary
        The ArUco dictionary.
    truth
        ``() -> (n, 3)`` true poses (emulation), to score the measured ones.
    clock
        ``() -> t`` the poses' time stamps (s); None: ``dt`` per step from 0
        (the emulator's time).
    """

    def __init__(
        self, link, camera, homography, tracker, marker_of, dictionary, truth=None, clock=None
    ) -> None:
        self.link = link
        self.dictionary = dictionary
        self.camera = camera
        self.h = homography
        self.tracker = tracker
        self.marker_of = marker_of
        self.truth = truth
        self.clock = clock
        self.t = 0.0 if clock is None else clock()
        self.errors = PoseErrors()
        #: robot-steps in which a robot was not seen
        self.unseen = 0

    def apply(self, world, command: np.ndarray, dt: float) -> None:
        before_send = getattr(self.camera, "before_send", None)
        if before_send is not None:
            before_send()
        for r, uid in enumerate(world.uid.tolist()):
            self.link.send_wheels(int(uid), float(command[r, 0]), float(command[r, 1]))
        frame = self.camera(dt)
        self.link.poll()
        self.t = self.t + dt if self.clock is None else self.clock()
        dets = [] if frame is None else detect_markers(frame, self.dictionary)
        poses = {p.id: p for p in self.tracker.update(dets, self.h, self.t)}
        measured = world.state[:, :3].copy()
        seen = np.zeros(world.n, dtype=bool)
        for r, uid in enumerate(world.uid.tolist()):
            p = poses.get(self.marker_of[int(uid)])
            if p is None or p.lost:
                continue
            measured[r] = (p.x, p.y, p.heading)
            seen[r] = p.seen
        self.unseen += int((~seen).sum())
        world.state[:, :3] = measured
        # the wheels as commanded (the robots' acks carry what they apply)
        world.state[:, 3:5] = np.clip(command, -self.link.max_speed, self.link.max_speed)
        if self.truth is not None:
            self.errors.add(measured, self.truth(), seen)


@dataclass
class LabSetup:
    """What every lab run needs from ``LAB.toml`` and its controller, checked.

    Attributes
    ----------
    link
        The ``[link]`` options; ``addresses`` its robots' own host:port.
    scenario
        The controller's scenario; ``probe`` a simulation built from it (its
        robots, dynamics and start poses).
    marker_of
        Robot uid -> marker id.
    dictionary
        The ArUco dictionary.
    """

    link: LinkModel
    addresses: dict[int, tuple[str, int]]
    scenario: Any
    probe: Any
    marker_of: dict[int, int]
    dictionary: Any

    @property
    def dynamics(self) -> Any:
        """The two-wheeled model's options (wheel base, speed limit)."""
        return self.probe.dynamics.options

    @property
    def max_speed(self) -> float:
        """The link's clip limit: ``[link] max_speed``, else the model's wheel limit."""
        return self.link.max_speed or (self.dynamics.max_wheel_speed or 1e9)

    def robot_hosts(self) -> dict[int, str]:
        """Every robot's host: its own ``[link] robots`` entry, else ``[link] address``."""
        return {u: self.addresses.get(u, (self.link.address, 0))[0] for u in self.marker_of}

    def command_link(self, clock, key: bytes, send_filter=None, first_seq: int = 1):
        """The :class:`~swarmshaper.lab.link.CommandLink` to the robots, tagging
        under ``key`` with a fresh nonce."""
        from swarmshaper.lab.link import CommandLink

        o = self.link
        return CommandLink(
            o.address,
            o.port_base,
            o.rate_hz,
            self.max_speed,
            clock=clock,
            send_filter=send_filter,
            addresses=self.addresses,
            first_seq=first_seq,
            key=key,
        )


def _key_path(cfg: LabConfig, link: LinkModel) -> Path | None:
    if link.key_file is None:
        return None
    p = Path(link.key_file)
    return p if p.is_absolute() else cfg.base_dir / p


def live_key(cfg: LabConfig, setup: LabSetup, insecure_loopback: bool = False) -> bytes:
    """The key of a live ``lab run``: ``[link] key_file``'s.

    Without ``key_file`` the run is refused, unless ``insecure_loopback``
    and every robot is on loopback: then the key is the one ``lab emulate``
    wrote beside the lab file (:func:`~swarmshaper.lab.keyfile.default_key_path`).

    Raises
    ------
    InputError
        No key, a robot not on loopback, or a bad key file (one line naming
        the field and the file).
    """
    from swarmshaper.lab.keyfile import FIELD, default_key_path, is_loopback, read_key

    path = _key_path(cfg, setup.link)
    if path is not None:
        return read_key(path)
    default = default_key_path(cfg.path or cfg.base_dir / "lab.toml")
    if not insecure_loopback:
        raise InputError(
            FIELD,
            "a live run needs the robots' key (a file of hex, mode 0600); give key_file, "
            f"or --insecure-loopback for robots on loopback ({default.name}, by lab emulate)",
        )
    for uid, host in sorted(setup.robot_hosts().items()):
        if not is_loopback(host):
            field = f"link.robots.{uid}" if uid in setup.addresses else "link.address"
            raise InputError(
                field, f"robot {uid} is at {host}: --insecure-loopback drives loopback robots only"
            )
    if not default.exists():
        raise InputError(FIELD, f"not given, and lab emulate wrote no key at {default}")
    return read_key(default)


def emulator_key(cfg: LabConfig, setup: LabSetup) -> tuple[bytes, Path | None]:
    """The key of ``lab emulate``'s robots, and where to write it.

    With ``[link] key_file``: its key, and None (nothing to write).
    Without: a fresh key, and the path beside the lab file where the caller
    writes it (:func:`~swarmshaper.lab.keyfile.write_key`) once the
    emulator is up, so that bad input writes nothing.
    """
    from swarmshaper.lab.keyfile import default_key_path, new_key, read_key

    path = _key_path(cfg, setup.link)
    if path is not None:
        return read_key(path), None
    return new_key(), default_key_path(cfg.path or cfg.base_dir / "lab.toml")


def lab_setup(cfg: LabConfig) -> LabSetup:
    """Check the ``[link]`` and ``[controller]`` tables, load the controller's
    scenario (two-wheeled robots) and map its robots to their markers."""
    from swarmshaper.build import build_simulation
    from swarmshaper.scenario import load_scenario

    link_o = validate_options(LinkModel, cfg.extra.get("link"), "link")
    addresses = robot_addresses(link_o)
    link_o = link_o.model_copy(update={"address": ipv4_host(link_o.address, "link.address")})
    if "controller" not in cfg.extra:
        raise InputError("controller", 'required table is missing (scenario = "file.toml")')
    ctl = validate_options(ControllerModel, cfg.extra["controller"], "controller")
    path = Path(ctl.scenario)
    path = path if path.is_absolute() else cfg.base_dir / path
    try:
        sc = load_scenario(path)
    except InputError as e:
        raise InputError(f"controller.scenario ({path.name}): {e.field}", e.problem) from None
    probe = build_simulation(sc)
    if probe.dynamics.name != "two-wheeled":
        raise InputError("controller.scenario", "the lab drives two-wheeled robots")
    n = probe.world.n
    if n > 39:
        raise InputError(
            "controller.scenario", f"{n} robots: DICT_4X4_50 has room for 39 robot markers"
        )
    if cfg.robots is None:  # robot uid u carries marker u + 1
        marker_of = {int(u): int(u) + 1 for u in probe.world.uid}
    else:  # [markers] robots: marker id -> robot uid
        marker_of = {uid: mid for mid, uid in cfg.robots.items()}
        missing = sorted(set(map(int, probe.world.uid)) - set(marker_of))
        if missing:
            raise InputError("markers.robots", f"no marker for robot {missing[0]}")
    if cfg.reference is not None and set(marker_of.values()) & set(cfg.reference):
        raise InputError("calibration.reference", "reference ids must be above the robots' (1..n)")
    dictionary = aruco_dictionary(cfg.dictionary)
    return LabSetup(link_o, addresses, sc, probe, marker_of, dictionary)


def emulated_lab(cfg: LabConfig, setup: LabSetup, key: bytes, drop=None, saved_seq: int = 0):
    """The :class:`~swarmshaper.lab.emulator.EmulatedLab` of ``[emulator]``: the
    controller's robots at its start poses, on their UDP ports, holding ``key``
    (and starting from ``saved_seq``), and the camera."""
    from swarmshaper.lab.emulator import EmulatedLab
    from swarmshaper.lab.render import FrameCamera

    emu = validate_options(EmulatorModel, cfg.extra.get("emulator"), "emulator")
    if cfg.reference is None:
        raise InputError("calibration.reference", "the emulator draws reference markers: give them")
    camera = FrameCamera(
        width=emu.width,
        height=emu.height,
        px_per_m=emu.px_per_m,
        centre=_table_centre(cfg.reference),
        k1=emu.k1,
        blur=emu.blur,
        noise=emu.noise,
    )
    probe = setup.probe
    o = setup.dynamics
    lab = EmulatedLab(
        probe.world.state[:, :3],
        [setup.marker_of[int(u)] for u in probe.world.uid],
        cfg.reference,
        camera,
        cfg.marker_size,
        setup.dictionary,
        wheel_base=float(o.wheel_base),
        max_wheel_speed=o.max_wheel_speed,
        dead_zone=emu.dead_zone,
        latency=emu.latency_s,
        watchdog=setup.link.watchdog_s,
        port_base=setup.link.port_base,
        rng=np.random.default_rng(emu.seed),
        drop=drop,
        key=key,
        saved_seq=saved_seq,
    )
    return lab, emu


def run_emulated(cfg: LabConfig, progress=None) -> Any:
    """An emulated lab run of the ``[controller]`` scenario: a
    :class:`~swarmshaper.runner.RunResult` (the ``simulate`` metrics plus
    ``link``, ``poses``, ``emulated`` and ``final_true_positions``; the
    recording holds the measured poses the controller used).

    The link's key is a fresh one held in memory (``[link] key_file`` is not
    read); the run starts with :meth:`~swarmshaper.lab.link.CommandLink.start_session`."""
    from swarmshaper.build import build_simulation
    from swarmshaper.lab.keyfile import new_key
    from swarmshaper.runner import result_of

    setup = lab_setup(cfg)
    sc, marker_of, dictionary = setup.scenario, setup.marker_of, setup.dictionary
    key = new_key()
    lab, emu = emulated_lab(cfg, setup, key)
    loss_rng = np.random.default_rng(emu.seed + 1)

    def lossy(data, dest):
        return [] if emu.loss and loss_rng.random() < emu.loss else [(data, dest)]

    link = None
    try:
        link = setup.command_link(lambda: lab.t, key, lossy)
        # the emulated robots read their sockets between the resends (no time passes)
        resume_acked = link.start_session(sorted(marker_of), lab.receive, rounds=10, polls=1)
        dets = detect_markers(lab.frame(), dictionary)
        h = calibrate(dets, cfg.reference)
        tracker = PoseTracker(cfg.lost_after, set(marker_of.values()), set(cfg.reference))

        def step_and_frame(dt: float) -> np.ndarray:
            lab.receive()
            lab.advance(dt)
            return lab.frame()

        plant = LabPlant(
            link, step_and_frame, h, tracker, marker_of, dictionary, truth=lambda: lab.poses
        )
        sim = build_simulation(sc, plant=plant)
        out = sim.run(progress)
        result = result_of(sc, sim, out)
        metrics = result.metrics
        metrics["link"] = link.stats.summary()
        metrics["resume_acked"] = resume_acked
        metrics["poses"] = plant.errors.summary()
        metrics["emulated"] = True
        true_final = lab.poses
        metrics["final_true_positions"] = np.round(true_final[:, :2], 6).tolist()
        return result
    finally:
        if link is not None:
            link.emergency_stop(list(marker_of))
            link.close()
        lab.close()


def _table_centre(reference: dict[int, tuple[float, float]]) -> tuple[float, float]:
    p = np.array(list(reference.values()), dtype=float)
    c = (p.min(axis=0) + p.max(axis=0)) / 2.0
    return float(c[0]), float(c[1])
