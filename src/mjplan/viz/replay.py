"""Replay a plan in meshcat: the robot's visual geometry, animated, with the tool trace.

:func:`build_scene` loads the robot's URDF visuals through Pinocchio's meshcat
visualizer, records the plan as a meshcat animation at real time (and the nominal beside
it, translated so the two do not overlap), and draws the tool's path as a line.
:func:`write_html` saves the scene as one standalone HTML file that plays offline: the
viewer's JavaScript, the geometry and the animation are all inside it.

Open the file with ``#t=SECONDS`` after its name to show the motion paused at that time
(what the browser test does); without it, the animation plays from the start.
"""

from __future__ import annotations

import atexit
import contextlib
import io
import os
import subprocess
import sys
import tempfile
import typing
from dataclasses import dataclass
from pathlib import Path

import meshcat
import meshcat.animation
import meshcat.geometry as mg
import meshcat.transformations as mtf
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

import mjplan
from mjplan.exceptions import MjplanError
from mjplan.io import REPLAY_MARKER, RunData, is_replay_html
from mjplan.robot import Robot

FloatArray = NDArray[np.float64]

# Pauses the animation at #t=SECONDS once the embedded commands (fetched data: URIs,
# asynchronous) have loaded it, and says so in the page title for a test to see.
_SEEK_SCRIPT = """
<script>
(function () {
  var m = /[#&]t=([0-9.]+)/.exec(window.location.hash);
  var tries = 0;
  function ready() {
    return typeof viewer !== "undefined" && viewer.animator &&
           viewer.animator.actions.length > 0;
  }
  function go() {
    if (!ready()) {
      if (++tries < 400) { setTimeout(go, 25); }
      return;
    }
    if (m) {
      var t = parseFloat(m[1]);
      viewer.animator.pause();
      viewer.animator.seek(t);
      viewer.set_dirty();
      document.title = "mjplan replay t=" + t;
    } else {
      document.title = "mjplan replay";
    }
  }
  go();
})();
</script>
"""


class ReplayError(MjplanError):
    """A replay that cannot be made (bad frame rate, an unwritable output path)."""


@dataclass(frozen=True)
class ReplayScene:
    """What :func:`build_scene` put in the viewer.

    Attributes:
        viewer: The meshcat visualizer (its server runs until the process ends).
        frames: Animation frames. fps: Frame rate [1/s]. duration: Motion length [s].
        nominal_offset: Translation of the nominal's copy [m], or None if not shown.
    """

    viewer: meshcat.Visualizer
    frames: int
    fps: float
    duration: float
    nominal_offset: FloatArray | None


def new_viewer(host: str = "127.0.0.1") -> meshcat.Visualizer:
    """Start a local meshcat server and return a viewer on it (its URL: ``viewer.url()``).

    The server (:mod:`mjplan.viz.meshcat_server`) listens on ``host`` only, loopback by
    default, so the viewer is not offered to the network unless asked; on Linux it ends
    with this process however this process ends. Stop it with :func:`close_viewer`.

    Args:
        host: Address the web and ZeroMQ servers bind to (``0.0.0.0``: every interface).

    Raises:
        ReplayError: The server did not start (the message has its last error line).
    """
    env = dict(os.environ)
    roots = {str(Path(str(p.__file__)).resolve().parents[1]) for p in (meshcat, mjplan)}
    env["PYTHONPATH"] = os.pathsep.join([*sorted(roots), env.get("PYTHONPATH", "")]).rstrip(
        os.pathsep
    )
    cmd = [sys.executable, "-u", "-m", "mjplan.viz.meshcat_server"]
    log = tempfile.TemporaryFile()  # its stderr: read on failure, never a pipe that fills
    proc = subprocess.Popen(
        [*cmd, "--host", host, "--parent", str(os.getpid())],
        stdout=subprocess.PIPE,
        stderr=log,
        env=env,
        start_new_session=True,  # Ctrl-C in a notebook cell must not take the viewer down
    )
    try:
        urls: dict[str, str] = {}
        stdout: typing.IO[bytes] = proc.stdout  # type: ignore[assignment]  # PIPE above
        while len(urls) < 2:
            line = stdout.readline().decode(errors="replace").strip()
            if not line:
                proc.wait(timeout=10)
                log.seek(0)
                lines = log.read().decode(errors="replace").strip().splitlines() or ["no output"]
                raise ReplayError(
                    f"the meshcat server did not start on host {host!r}: {lines[-1][:200]}"
                )
            key, _, value = line.partition("=")
            urls[key] = value
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints its URL; we do not
            viewer = meshcat.Visualizer(zmq_url=urls["zmq_url"])
        viewer.window.server_proc = proc
        viewer.window.web_url = urls["web_url"]
        atexit.register(close_viewer, viewer)  # where no kernel ties it to this process
        return viewer
    except BaseException:
        proc.kill()
        proc.wait()
        raise
    finally:
        log.close()


def close_viewer(viewer: meshcat.Visualizer) -> None:
    """Stop the meshcat server that :func:`new_viewer` started."""
    proc = getattr(viewer.window, "server_proc", None)
    if proc is not None and proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _full_q(robot: Robot, q: FloatArray) -> FloatArray:
    """Chain joints into the full model's configuration (locked joints at their values).

    A continuous joint's angle becomes its (cos, sin) pair (:meth:`Robot.full_configuration`).
    """
    return robot.full_configuration(q)


#: Triangles kept of each mesh: a replay shows motion, not machining detail, and the
#: viewer's file carries every vertex (the Panda's meshes have 135,000 triangles).
MAX_FACES = 1000


@dataclass(frozen=True)
class _Part:
    """One visual of the robot as the viewer draws it.

    Attributes:
        name: Its node's name under the robot's root.
        index: Its geometry object's index in the geometry model.
        geometry: The meshcat geometry (simplified for a mesh).
        material: Its colour.
        fix: Placement of the meshcat shape in the geometry's frame (meshcat's cylinders
            run along y, Pinocchio's along z).
    """

    name: str
    index: int
    geometry: mg.Geometry
    material: mg.Material
    fix: FloatArray


def _mesh(path: str, scale: FloatArray) -> mg.TriangularMeshGeometry:
    """A mesh file, scaled and simplified to at most :data:`MAX_FACES` triangles."""
    import trimesh  # yourdfpy's mesh library: loads DAE, STL, OBJ

    mesh: typing.Any = trimesh.load(path, force="mesh")  # a Trimesh (force="mesh")
    if len(mesh.faces) > MAX_FACES:
        # a DAE's triangles come unwelded (each with its own vertices): weld them first,
        # or the decimation collapses each on its own into a soup of slivers
        mesh.merge_vertices()
        mesh = mesh.simplify_quadric_decimation(face_count=MAX_FACES)
    vertices = np.asarray(mesh.vertices, dtype=np.float32) * np.asarray(scale, np.float32)
    return mg.TriangularMeshGeometry(vertices, np.asarray(mesh.faces, dtype=np.uint32))


def _shape(obj: pin.GeometryObject) -> tuple[mg.Geometry, FloatArray]:
    """The meshcat geometry of a geometry object, and the fix of its frame."""
    import coal

    g = obj.geometry
    eye = np.eye(4)
    if obj.meshPath and not isinstance(g, coal.Box | coal.Cylinder | coal.Sphere):
        return _mesh(obj.meshPath, obj.meshScale), eye
    if isinstance(g, coal.Box):
        return mg.Box(list(2.0 * np.asarray(g.halfSide))), eye
    if isinstance(g, coal.Sphere):
        return mg.Sphere(float(g.radius)), eye
    if isinstance(g, coal.Cylinder | coal.Capsule):
        fix = mtf.rotation_matrix(np.pi / 2, [1.0, 0.0, 0.0])  # meshcat's y axis to z
        return mg.Cylinder(2.0 * float(g.halfLength), float(g.radius)), fix
    raise ReplayError(
        f"geometry {obj.name!r} is a {type(g).__name__}, which the replay cannot draw"
    )


def _parts(robot: Robot) -> tuple[pin.GeometryModel, list[_Part]]:
    """The robot's visuals as viewer parts.

    Raises:
        ReplayError: A mesh the URDF names is missing or unreadable (Pinocchio and
            trimesh raise several kinds of error for it; all mean the same here).
    """
    try:
        model = robot.geometry(pin.GeometryType.VISUAL)
        parts = []
        for i, obj in enumerate(model.geometryObjects):
            geometry, fix = _shape(obj)
            rgba = np.asarray(obj.meshColor, dtype=float)
            color = int(np.clip(rgba[0], 0, 1) * 255) << 16 | int(np.clip(rgba[1], 0, 1) * 255) << 8
            color |= int(np.clip(rgba[2], 0, 1) * 255)
            material = mg.MeshPhongMaterial(
                color=color, opacity=float(rgba[3]), transparent=bool(rgba[3] < 1.0)
            )
            parts.append(_Part(f"{i:03d}_{obj.name}", i, geometry, material, fix))
    except ReplayError:
        raise
    except Exception as e:  # any failure here is a geometry the URDF names
        reason = " ".join(str(e).split())[:200]
        raise ReplayError(
            f"cannot load the visual geometry of {str(robot.urdf_path)!r} (package dirs "
            f"{[str(p) for p in robot.package_dirs]}, then the URDF's own folders): "
            f"{type(e).__name__}: {reason}"
        ) from e
    return model, parts


class _Poser:
    """Each part's placement in the robot's root at a joint configuration (4x4 each)."""

    def __init__(self, robot: Robot, geometry: pin.GeometryModel, parts: list[_Part]) -> None:
        self.robot, self.geometry, self.parts = robot, geometry, parts
        self.data = robot.full_model.createData()
        self.gdata = pin.GeometryData(geometry)

    def __call__(self, q: FloatArray) -> list[FloatArray]:
        model = self.robot.full_model
        pin.forwardKinematics(model, self.data, _full_q(self.robot, q))
        pin.updateGeometryPlacements(model, self.data, self.geometry, self.gdata)
        return [self.gdata.oMg[p.index].homogeneous @ p.fix for p in self.parts]


def _tool_points(robot: Robot, q: FloatArray) -> FloatArray:
    return np.array([robot.placement(qk).translation for qk in q]).T  # (3, K)


def _aim_camera(vis: meshcat.Visualizer, size: float) -> None:
    """Look at the origin (the orbit controls' target) from above and a little in front."""
    # the camera's frame is three.js's (y up, z toward the viewer): world (0, -0.4, 0.75) * size
    vis["/Cameras/default/rotated/<object>"].set_property(
        "position", [0.0, 0.75 * size, 0.4 * size]
    )
    vis["/Axes"].set_property("visible", False)  # the world axes would hide the base joint


def build_scene(
    run: RunData,
    *,
    viewer: meshcat.Visualizer | None = None,
    show_nominal: bool = True,
    fps: float = 30.0,
) -> ReplayScene:
    """Put the run's plan (and nominal) in a meshcat viewer as a real-time animation.

    Args:
        run: The run, read back by :func:`mjplan.io.load_run`.
        viewer: A viewer to draw into; default a new one (starts a local meshcat server).
        show_nominal: Also animate the nominal, translated beside the plan.
        fps: Animation frames per second of motion.
    """
    if not (np.isfinite(fps) and 1.0 <= fps <= 240.0):
        raise ReplayError(f"replay frame rate {fps} is out of range; use 1 to 240 frames/s")
    robot = run.problem.robot
    vis = viewer if viewer is not None else new_viewer()
    vis.delete()
    T = run.problem.settings.period
    duration = float(run.t[-1] - run.t[0])
    n_frames = int(np.floor(duration * fps)) + 1
    idx = np.minimum(np.round(np.arange(n_frames) / fps / T).astype(int), run.t.size - 1)
    trace = _tool_points(robot, run.q_plan[:: max(1, run.t.size // 4000)])
    ntrace = _tool_points(robot, run.q_nominal[:: max(1, run.t.size // 4000)])
    # Centre the scene on the origin, where the viewer's orbit controls look: the plan on
    # the left, the nominal on its right.
    lo = np.minimum(trace.min(axis=1), 0.0)
    hi = np.maximum(trace.max(axis=1), 0.0)
    center = (lo + hi) / 2
    width = float(hi[0] - lo[0]) + 0.5
    shift = {"plan": -center}
    offset = None
    if show_nominal:
        offset = np.array([width, 0.0, 0.0])
        shift = {"plan": -center - offset / 2, "nominal": -center + offset / 2}
    geometry, parts = _parts(robot)
    pose = _Poser(robot, geometry, parts)
    motions = {"plan": run.q_plan, "nominal": run.q_nominal}
    for name, pts, color in (("plan", trace, 0x1F5FBF), ("nominal", ntrace, 0x7F7F7F)):
        if name not in shift:
            continue
        for part, placement in zip(parts, pose(motions[name][0]), strict=True):
            # each mesh is sent once per robot; the animation moves it by placements
            vis[name][part.name].set_object(part.geometry, part.material)
            vis[name][part.name].set_transform(placement)
        vis[name].set_transform(mtf.translation_matrix(shift[name]))
        vis[f"{name}_trace"].set_transform(mtf.translation_matrix(shift[name]))
        vis[f"{name}_trace"].set_object(
            mg.Line(mg.PointsGeometry(pts), mg.LineBasicMaterial(color=color, linewidth=2))
        )
    _aim_camera(vis, float(np.max(hi - lo)) + (width if show_nominal else 0.0))
    anim = meshcat.animation.Animation(default_framerate=fps)
    for f, k in enumerate(idx):
        with anim.at_frame(vis, f) as frame:
            for name in shift:
                for part, placement in zip(parts, pose(motions[name][k]), strict=True):
                    frame[name][part.name].set_transform(placement)
    vis.set_animation(anim, play=True, repetitions=1)
    return ReplayScene(vis, n_frames, fps, duration, offset)


def check_html_target(path: str | Path, *, force: bool = False) -> Path:
    """Check, before anything is drawn, that an HTML replay may be written at ``path``.

    Args:
        path: The HTML file.
        force: Replace an existing file that is not an mjplan replay.

    Returns:
        The file, absolute.

    Raises:
        ReplayError: ``path`` is a folder, its folder does not exist, or it is a file
            mjplan did not write (unless ``force``).
    """
    out = Path(os.path.abspath(Path(path).expanduser()))
    if out.is_dir():
        raise ReplayError(f"{str(out)!r} is a folder; give the HTML file's name")
    if not out.parent.is_dir():
        raise ReplayError(f"folder {str(out.parent)!r} of the HTML file does not exist")
    if os.path.lexists(out) and not force and not is_replay_html(out):
        raise ReplayError(
            f"{str(out)!r} exists and is not an mjplan replay; mjplan does not replace it: "
            "choose another name, or pass --force"
        )
    return out


def write_html(
    run: RunData,
    path: str | Path,
    *,
    show_nominal: bool = True,
    fps: float = 30.0,
    force: bool = False,
    host: str = "127.0.0.1",
) -> Path:
    """Write a standalone HTML replay of the run (plays offline; see the module docs).

    The file is written beside its place and renamed into it when complete; it has the
    user's umask. An existing file is replaced only if it is an mjplan replay (or with
    ``force``).

    Args:
        run: The run.
        path: The HTML file.
        show_nominal: Also animate the nominal.
        fps: Animation frames per second of motion.
        force: Replace an existing file that is not an mjplan replay.
        host: Address of the meshcat server the scene is built in (it runs meanwhile).

    Returns:
        The file.

    Raises:
        ReplayError: See :func:`check_html_target`; or a mesh cannot be loaded, or
            writing failed (then the file there is unchanged).
    """
    out = check_html_target(path, force=force)
    scene = build_scene(run, viewer=new_viewer(host), show_nominal=show_nominal, fps=fps)
    try:
        html = scene.viewer.static_html()
    finally:
        close_viewer(scene.viewer)
    # the marker tells a later write (and a run folder's check) that mjplan wrote this file
    html = html.replace("</body>", _SEEK_SCRIPT + f"<!-- {REPLAY_MARKER} -->\n</body>", 1)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", dir=out.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(html)
        mask = os.umask(0o022)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)  # mkstemp makes it private; a replay is for sharing
        os.replace(tmp, out)
    except OSError as e:
        Path(tmp).unlink(missing_ok=True)
        raise ReplayError(f"cannot write {str(out)!r}: {e.strerror or e}; it is unchanged") from e
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out
