"""The takes of myosuite's MyoDM reference data: real GRAB captures retargeted to the MyoHand.

A take ``MyoHand_<object>_<action>.npz`` holds ``time`` (T,) s at 50 Hz, ``robot`` (T, 29) the
MyoHand's joint angles in the MuJoCo model's qpos order (the arm's three slides and three
hinges, then the 23 hand angles; m and rad) and ``object`` (T, 7) the object's position (m)
then its unit quaternion (w, x, y, z). Every take is a right hand. The files are read from
the installed package and never copied into the project.
"""

from __future__ import annotations

import importlib.util
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.data.records import DataFormatError

TAKE_PREFIX = "MyoHand_"
ROBOT_DOF = 29
MIN_TAKE_FRAMES = 2


@dataclass(frozen=True)
class MyoTake:
    """One take: ``name`` ``<object>_<action>``, ``object_name``, ``action``, ``path``; ``time`` (T,) s;
    ``robot`` (T,29) qpos of the MyoHand; ``object_position`` (T,3) m; ``object_quaternion``
    (T,4) (w,x,y,z), unit."""

    name: str
    object_name: str
    action: str
    path: Path
    time: np.ndarray
    robot: np.ndarray
    object_position: np.ndarray
    object_quaternion: np.ndarray

    @property
    def num_frames(self) -> int:
        return int(len(self.time))

    @property
    def fps(self) -> float:
        """The take's frame rate (Hz) from its time stamps (50 for every shipped take)."""
        return float((self.num_frames - 1) / (self.time[-1] - self.time[0]))


def myodm_data_dir() -> Path | None:
    """Where the installed myosuite keeps the MyoDM takes, or None without the package
    (located without importing it: myosuite's import needs gym)."""
    spec = importlib.util.find_spec("myosuite")
    if spec is None or not spec.submodule_search_locations:
        return None
    path = Path(list(spec.submodule_search_locations)[0]) / "envs" / "myo" / "myodm" / "data"
    return path if path.is_dir() else None


def myohand_model_xml() -> Path | None:
    """The MyoHand-with-object MuJoCo model of the installed myosuite (``OBJECT_NAME`` in its
    text names the object), or None without the package."""
    spec = importlib.util.find_spec("myosuite")
    if spec is None or not spec.submodule_search_locations:
        return None
    path = Path(list(spec.submodule_search_locations)[0]) / "envs" / "myo" / "assets" / "hand" / "myohand_object.xml"
    return path if path.is_file() else None


def list_take_files(data_dir: str | Path) -> list[Path]:
    """Every ``MyoHand_*.npz`` of ``data_dir``, sorted by name."""
    data_dir = Path(data_dir)
    if not data_dir.is_dir():
        raise FileNotFoundError(f"{data_dir}: MyoDM take folder not found")
    files = sorted(data_dir.glob(f"{TAKE_PREFIX}*.npz"))
    if not files:
        raise FileNotFoundError(f"{data_dir}: no {TAKE_PREFIX}<object>_<action>.npz takes in it")
    return files


def take_name(path: str | Path) -> tuple[str, str, str]:
    """(name, object, action) of a take file: ``MyoHand_mug_drink3.npz`` -> (``mug_drink3``, ``mug``,
    ``drink3``)."""
    stem = Path(path).stem
    if not stem.startswith(TAKE_PREFIX) or "_" not in stem[len(TAKE_PREFIX):]:
        raise DataFormatError(f"{path}: not a take name ({TAKE_PREFIX}<object>_<action>.npz)")
    name = stem[len(TAKE_PREFIX):]
    obj, action = name.split("_", 1)
    return name, obj, action


def _array(data, key: str, path: Path, width: int | None) -> np.ndarray:
    if key not in data.files:
        raise DataFormatError(f"{path}: missing key '{key}'")
    try:
        arr = np.asarray(data[key], dtype=np.float64)
    except (TypeError, ValueError):
        raise DataFormatError(f"{path}: '{key}' is not numeric") from None
    shape = "(T,)" if width is None else f"(T, {width})"
    if (width is None and arr.ndim != 1) or (width is not None and (arr.ndim != 2 or arr.shape[1] != width)):
        raise DataFormatError(f"{path}: '{key}' has shape {arr.shape}, expected {shape}")
    if not np.isfinite(arr).all():
        raise DataFormatError(f"{path}: '{key}' contains NaN or infinite values")
    return arr


def read_take(path: str | Path) -> MyoTake:
    """One take, checked: the three arrays present, numeric, finite, of one length T >= 2;
    time strictly increasing; unit quaternions (to 1e-3). Any other file is a
    :class:`DataFormatError` naming it and the problem (pickled objects are refused)."""
    path = Path(path)
    name, obj, action = take_name(path)
    if not path.is_file():
        raise DataFormatError(f"{path}: take not found")
    try:
        with np.load(path, allow_pickle=False) as data:
            time = _array(data, "time", path, None)
            robot = _array(data, "robot", path, ROBOT_DOF)
            pose = _array(data, "object", path, 7)
    except DataFormatError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise DataFormatError(f"{path}: unreadable take ({type(exc).__name__}: {exc})") from None
    if not len(time) == len(robot) == len(pose):
        raise DataFormatError(f"{path}: time, robot and object have {len(time)}, {len(robot)} and {len(pose)} frames")
    if len(time) < MIN_TAKE_FRAMES:
        raise DataFormatError(f"{path}: {len(time)} frame(s), at least {MIN_TAKE_FRAMES} needed")
    if not (np.diff(time) > 0).all():
        raise DataFormatError(f"{path}: 'time' is not strictly increasing")
    norms = np.linalg.norm(pose[:, 3:], axis=1)
    if np.abs(norms - 1.0).max() > 1e-3:
        raise DataFormatError(f"{path}: 'object' quaternions are not unit (norm {norms.min():.4f}..{norms.max():.4f})")
    return MyoTake(name, obj, action, path, time, robot, pose[:, :3], pose[:, 3:] / norms[:, None])
