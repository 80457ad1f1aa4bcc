"""The episode file: one recorded demonstration, everything later stages need, byte-deterministic.

One file ``episode_<seed:07d>.npz`` per episode, in a folder with a ``manifest.json``. The file is
a zip that ``numpy.load`` can open: one ``.npy`` member per array and a ``meta.json`` member with
the rest (prompts, task, scene, gesture points, camera, seed, ood, success, recording config).

Arrays (L = number of control steps; ``frames[t]`` is what the camera saw when ``actions[t]`` was
chosen):

==============  ===============  ===========================================================
frames          (L, H, W, 3) u8  the camera's frames, every step
actions         (L, 7) f32       dx, dy, dz, droll, dpitch, dyaw (end-effector frame), gripper
ee_pose         (L, 7) f32       end-effector (link 11) xyz + quaternion xyzw, world frame
gripper         (L,) f32         the gripper command in [-1, 1] (+1 open, -1 closed)
finger_width    (L,) f32         the measured opening between the fingers (metres)
block_poses     (L, 4, 7) f32    each block's centre xyz + quaternion xyzw
==============  ===============  ===========================================================

``gesture``: ``pick_px`` (x, y) is the picked block's centre projected into ``frames[pick_frame]``,
the first step whose gripper command is "close"; ``place_px`` is the picked block's centre
projected into ``frames[place_frame]``, the first step after that whose command is "open" (the
release). Pixel centres are at integer coordinates (see ``ttlib.sim.camera``).

Why write the zip by hand: ``np.savez`` stamps the current time into the archive, so the same
episode would give different bytes on every run. Here every member has a fixed date, fixed
attributes and a fixed order, JSON is written with sorted keys, so the same seed always gives the
same bytes, and the manifest's sha256 content hashes mean something.
"""
from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

FORMAT = "ttlib-episode/1"
MANIFEST = "manifest.json"
ARRAYS = {  # name -> dtype on disk
    "frames": np.uint8, "actions": np.float32, "ee_pose": np.float32, "gripper": np.float32,
    "finger_width": np.float32, "block_poses": np.float32,
}
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


@dataclass
class Episode:
    """One demonstration (see the module docstring for each field's meaning)."""

    frames: np.ndarray
    actions: np.ndarray
    ee_pose: np.ndarray
    gripper: np.ndarray
    finger_width: np.ndarray
    block_poses: np.ndarray
    prompt: str
    deictic_prompt: str
    task: dict
    scene: dict
    gesture: dict
    camera: dict
    seed: int
    ood: bool
    success: dict
    goal: list = field(default_factory=list)
    config: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return int(np.shape(self.actions)[0])

    @property
    def image_hw(self) -> tuple[int, int]:
        return tuple(self.frames.shape[1:3])

    def meta(self) -> dict:
        """Everything but the arrays, as plain JSON-able data."""
        return {"format": FORMAT, "prompt": self.prompt, "deictic_prompt": self.deictic_prompt,
                "task": self.task, "scene": self.scene, "gesture": self.gesture,
                "camera": self.camera, "seed": int(self.seed), "ood": bool(self.ood),
                "success": self.success, "goal": [float(v) for v in self.goal],
                "config": self.config, "length": len(self)}

    def check(self) -> None:
        """ValueError if the arrays disagree on length or shape."""
        n = len(self)
        shapes = {"frames": (n, None, None, 3), "actions": (n, 7), "ee_pose": (n, 7),
                  "gripper": (n,), "finger_width": (n,), "block_poses": (n, None, 7)}
        for name, want in shapes.items():
            got = np.shape(getattr(self, name))
            if len(got) != len(want) or any(w is not None and w != g for w, g in zip(want, got)):
                raise ValueError(f"episode field {name} has shape {got}, expected {want} (None: any)")


def episode_filename(seed: int) -> str:
    return f"episode_{int(seed):07d}.npz"


def _json_bytes(obj) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def _npy_bytes(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.ascontiguousarray(a), allow_pickle=False)
    return buf.getvalue()


def _zip_member(zf: zipfile.ZipFile, name: str, data: bytes) -> None:
    info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
    info.compress_type = zipfile.ZIP_DEFLATED
    info.create_system = 3
    info.external_attr = 0o644 << 16
    zf.writestr(info, data, compress_type=zipfile.ZIP_DEFLATED, compresslevel=6)


def episode_bytes(ep: Episode) -> bytes:
    """The file's exact bytes (deterministic: fixed member order, dates and attributes)."""
    ep.check()
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, dtype in ARRAYS.items():
            _zip_member(zf, name + ".npy", _npy_bytes(np.asarray(getattr(ep, name), dtype=dtype)))
        _zip_member(zf, "meta.json", _json_bytes(ep.meta()))
    return buf.getvalue()


def atomic_write_bytes(path, data: bytes) -> None:
    """Write to a temporary name beside ``path``, then rename: a reader never sees half a file."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def atomic_save_npy(path, array) -> None:
    """``np.save`` through :func:`atomic_write_bytes`: processes filling one cache side by side
    never read half an array."""
    buf = io.BytesIO()
    np.save(buf, np.asarray(array), allow_pickle=False)
    atomic_write_bytes(path, buf.getvalue())


def save_episode(path, ep: Episode) -> str:
    """Write an episode atomically; returns the sha256 of the file's bytes."""
    data = episode_bytes(ep)
    atomic_write_bytes(path, data)
    return hashlib.sha256(data).hexdigest()


def file_sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def load_episode(path) -> Episode:
    """Read one episode file (FileNotFoundError / ValueError with the reason if it is not one)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no episode file at {path}; record some with "
                                f"`python -m ttlib data record --episodes N --seeds A:B --out DIR`")
    try:
        with zipfile.ZipFile(path) as zf:
            meta = json.loads(zf.read("meta.json"))
            arrays = {name: np.lib.format.read_array(io.BytesIO(zf.read(name + ".npy")),
                                                     allow_pickle=False) for name in ARRAYS}
    except (zipfile.BadZipFile, KeyError, ValueError, OSError) as e:
        raise ValueError(f"{path} is not a readable episode file ({e}); delete it and record again") from e
    if meta.get("format") != FORMAT:
        raise ValueError(f"{path} has format {meta.get('format')!r}, this ttlib reads {FORMAT!r}")
    ep = Episode(**arrays, prompt=meta["prompt"], deictic_prompt=meta["deictic_prompt"],
                 task=meta["task"], scene=meta["scene"], gesture=meta["gesture"],
                 camera=meta["camera"], seed=int(meta["seed"]), ood=bool(meta["ood"]),
                 success=meta["success"], goal=meta.get("goal", []), config=meta.get("config", {}))
    ep.check()
    return ep


def read_manifest(folder) -> dict | None:
    """The folder's manifest, or None if it has none."""
    path = Path(folder) / MANIFEST
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path} is not valid JSON ({e}); delete it or record with --overwrite") from e


def write_manifest(folder, manifest: dict) -> None:
    """Write the manifest atomically (sorted keys, indented, so diffs stay readable)."""
    data = (json.dumps(manifest, sort_keys=True, indent=1) + "\n").encode()
    atomic_write_bytes(Path(folder) / MANIFEST, data)


FRAMES_CACHE = ".frames"   # a folder's decompressed frames, for share_frames


def shared_frames(path: Path, entry: dict, frames: np.ndarray) -> np.ndarray:
    """An episode's ``frames`` as a copy-on-write memory map of an uncompressed copy beside the
    folder's files (``<folder>/.frames/<sha256>.npy``, written once). Processes that train on the
    same folder then share one copy in the page cache instead of each holding its own (3,500
    episodes are about 5 GB of frames)."""
    cache = path.parent / FRAMES_CACHE / f"{entry['sha256']}.npy"
    if not cache.is_file():
        cache.parent.mkdir(exist_ok=True)
        atomic_save_npy(cache, frames)
    return np.load(cache, mmap_mode="c")


def load_folder(folder, limit: int | None = None, ood: bool | None = None,
                verify: bool = False, share_frames: bool = False) -> list[Episode]:
    """The episodes a manifest lists, in seed order (``ood`` filters; ``verify`` checks hashes).

    ``share_frames``: each episode's frames are a memory map of a decompressed copy (see
    :func:`shared_frames`), for trainings that run side by side on the same demonstrations."""
    folder = Path(folder)
    manifest = read_manifest(folder)
    if manifest is None:
        raise FileNotFoundError(f"{folder} has no {MANIFEST}; is it an episode folder? Record one "
                                f"with `python -m ttlib data record ... --out {folder}`")
    out = []
    for entry in sorted(manifest["episodes"], key=lambda e: e["seed"]):
        if ood is not None and bool(entry["ood"]) != ood:
            continue
        path = folder / entry["file"]
        if verify and file_sha256(path) != entry["sha256"]:
            raise ValueError(f"{path} does not match its sha256 in the manifest; record it again")
        ep = load_episode(path)
        if share_frames and entry.get("sha256"):
            shared = shared_frames(path, entry, ep.frames)
            if shared.shape != ep.frames.shape:
                raise ValueError(f"{path}: its cached frames are {shared.shape}, the file's "
                                 f"{ep.frames.shape}; delete {path.parent / FRAMES_CACHE}")
            ep.frames = shared
        out.append(ep)
        if limit is not None and len(out) >= limit:
            break
    return out


def sample_episodes_dir() -> Path:
    """The shipped sample folder ``data_samples/episodes`` (in-distribution and OOD episodes)."""
    from ttlib import config

    return config.DATA_SAMPLES / "episodes"
