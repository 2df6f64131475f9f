"""The dataset manifest (``manifest.json``): schema, parser and serializer.

Example (one run shown)::

    {
      "format": "bikeopt-dataset", "version": 1,
      "kind": "lateral", "sample_rate": 1000.0,
      "channels": [{"name": "time", "unit": "s"}, {"name": "w", "unit": "N"}, ...],
      "runs": [{"run_id": "rider01_v2.8_haptics-on", "file": "runs/rider01_v2.8_haptics-on.npy",
                "rider": "rider01", "speed": 2.8, "condition": "haptics-on",
                "perturbation": "lateral", "subset": "train", "n_samples": 60000,
                "sha256": "...", "fingerprint": {"delta": [mean, rms, projection], ...}}],
      "truth": "truth.json",
      "description": "..."
    }

``sha256`` (of the run file's bytes) is optional; when present the loader checks it.
``fingerprint`` (:mod:`bikeopt.data.fingerprint`: mean, RMS and sign projection of every column,
numbers that survive another CPU within a tolerance where the bytes do not) is optional; bikeopt's
writers record it, and :func:`bikeopt.data.identity.dataset_identity` needs it to identify a
generated dataset by what made it. ``truth``, ``description`` and ``generator`` are optional.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from bikeopt.data.format import (
    COLUMNS,
    CONDITIONS,
    FORMAT_NAME,
    FORMAT_VERSION,
    KINDS,
    PERTURBATIONS,
    SUBSETS,
    units_for,
)
from bikeopt.errors import BikeoptInputError
from bikeopt.io import read_json
from bikeopt.limits import plausible_limit

MANIFEST = "manifest.json"
RUN_SUFFIXES = (".csv", ".npy")
_RUN_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")
_CHANNEL_KEYS = ("name", "unit")
_REQUIRED_RUN_KEYS = ("run_id", "file", "rider", "speed", "condition", "perturbation",
                      "subset", "n_samples")
_OPTIONAL_RUN_KEYS = ("sha256", "fingerprint")


@dataclass(frozen=True)
class RunEntry:
    """One run as the manifest describes it (before its file is read).

    Attributes
    ----------
    run_id : str
        Unique name within the dataset: letters, digits and ``_ . + -``.
    file : str
        Run file relative to the dataset folder (POSIX separators), ending in ``.csv`` or
        ``.npy``.
    rider : str
        Rider identifier.
    speed : float
        Nominal forward speed [m/s].
    condition : {"haptics-on", "haptics-off"}
        Steer-by-wire haptic feedback during the trial.
    perturbation : {"lateral", "steering"}
        Perturbation kind (the dataset's kind).
    subset : {"train", "validation"}
        Which half of the riders the run belongs to.
    n_samples : int
        Number of rows the file must hold (>= 2).
    sha256 : str or None
        Hex digest of the file's bytes, or None when the manifest gives none.
    fingerprint : dict or None
        Column -> ``[mean, rms, projection]`` of the file's columns (in their units;
        :func:`bikeopt.data.fingerprint.fingerprint`), or None when the manifest gives none.
    """

    run_id: str
    file: str
    rider: str
    speed: float
    condition: str
    perturbation: str
    subset: str
    n_samples: int
    sha256: str | None = None
    fingerprint: dict | None = dataclasses.field(default=None, compare=False)

    def to_json(self) -> dict[str, Any]:
        """The entry as a JSON object of the manifest's ``runs`` list (optional keys if known)."""
        out = {k: getattr(self, k) for k in _REQUIRED_RUN_KEYS}
        for key in _OPTIONAL_RUN_KEYS:
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        return out


@dataclass(frozen=True)
class Manifest:
    """The parsed ``manifest.json``.

    Attributes
    ----------
    kind : str
        ``"lateral"`` or ``"steering"``.
    sample_rate : float
        Sample rate of every run [Hz].
    channels : tuple of (str, str)
        ``(name, unit)`` in the order run files are written.
    runs : tuple of RunEntry
        One entry per run, in manifest order.
    truth : str or None
        File name of the ground truth, relative to the folder.
    description : str
        Free text describing the dataset (may be empty).
    generator : dict or None
        For synthetic datasets: generator name, version, settings and their hash.
    """

    kind: str
    sample_rate: float
    channels: tuple
    runs: tuple
    truth: str | None = None
    description: str = ""
    generator: dict | None = None

    def to_json(self) -> dict[str, Any]:
        """The manifest as the JSON object of ``manifest.json`` (optional keys only if set)."""
        out = {"format": FORMAT_NAME, "version": FORMAT_VERSION, "kind": self.kind,
               "sample_rate": self.sample_rate,
               "channels": [{"name": n, "unit": u} for n, u in self.channels],
               "runs": [r.to_json() for r in self.runs]}
        if self.truth is not None:
            out["truth"] = self.truth
        if self.description:
            out["description"] = self.description
        if self.generator is not None:
            out["generator"] = self.generator
        return out

    def dumps(self) -> str:
        """Canonical JSON text: the same manifest always gives the same bytes.

        Returns
        -------
        str
            :meth:`to_json` with sorted keys and an indentation of 1, ending in a newline;
            NaN and infinity refused.
        """
        return json.dumps(self.to_json(), indent=1, sort_keys=True, allow_nan=False) + "\n"


def read_manifest(folder: Path) -> Manifest:
    """Read and validate ``folder/manifest.json`` (run files are not opened here).

    Parameters
    ----------
    folder : str or Path
        Dataset folder.

    Returns
    -------
    Manifest

    Raises
    ------
    BikeoptInputError
        If the folder or its manifest is missing, is not JSON, or breaks the schema.
    """
    path = Path(folder) / MANIFEST
    if not Path(folder).is_dir():
        raise BikeoptInputError("dataset folder", str(folder), "an existing folder")
    if not path.is_file():
        raise BikeoptInputError("manifest", str(path), f"a {MANIFEST} in the dataset folder")
    return parse_manifest(read_json(path, "manifest"), str(path))


def _get(obj: dict, key: str, where: str, prefix: str = ""):
    if key not in obj:
        raise BikeoptInputError(f"{prefix}{key}", "missing", "a value", where)
    return obj[key]


def _number(value, field: str, where: str, positive: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise BikeoptInputError(field, value, "a finite number", where)
    if positive and value <= 0:
        raise BikeoptInputError(field, value, "a number > 0", where)
    return float(value)


def _speed(value, field: str, where: str) -> float:
    speed = _number(value, field, where)
    limit, unit, reason = plausible_limit("speed")
    if speed > limit:
        raise BikeoptInputError(field, value, f"a nominal speed <= {limit:g} {unit} ({reason})",
                                where)
    return speed


def _text(value, field: str, where: str) -> str:
    if not isinstance(value, str) or not value:
        raise BikeoptInputError(field, value, "a non-empty string", where)
    return value


def _choice(value, field: str, allowed, where: str) -> str:
    if value not in allowed:
        raise BikeoptInputError(field, value, f"one of {list(allowed)}", where)
    return value


def _relative_file(value, field: str, where: str) -> str:
    """A '/'-separated path inside the folder, normalized (``runs/./x.csv`` -> ``runs/x.csv``)
    so that two spellings of one file are recognised as one."""
    text = _text(value, field, where)
    p = PurePosixPath(text)
    if p.is_absolute() or ".." in p.parts or "\\" in text or "\x00" in text:
        raise BikeoptInputError(field, text, "a path inside the dataset folder, '/'-separated",
                                where)
    if str(p) in (".", ""):
        raise BikeoptInputError(field, text, "a file path inside the dataset folder", where)
    return str(p)


def parse_manifest(obj: Any, where: str = MANIFEST) -> Manifest:
    """Validate a manifest object (as decoded from JSON) and return a :class:`Manifest`.

    Parameters
    ----------
    obj : object
        The decoded JSON value of ``manifest.json``.
    where : str
        The manifest's path, for error messages.

    Returns
    -------
    Manifest

    Raises
    ------
    BikeoptInputError
        Naming the manifest, the field (``runs[3].condition``) and what was expected.
    """
    if not isinstance(obj, dict):
        raise BikeoptInputError("manifest", type(obj).__name__, "a JSON object", where)
    if obj.get("format") != FORMAT_NAME:
        raise BikeoptInputError("format", obj.get("format"), repr(FORMAT_NAME), where)
    version = obj.get("version")
    if isinstance(version, bool) or not isinstance(version, int) \
            or not 1 <= version <= FORMAT_VERSION:
        raise BikeoptInputError("version", version, f"an integer 1..{FORMAT_VERSION}", where)
    kind = _choice(_get(obj, "kind", where), "kind", KINDS, where)
    rate = _number(_get(obj, "sample_rate", where), "sample_rate", where)
    channels = _parse_channels(_get(obj, "channels", where), kind, where)
    runs_obj = _get(obj, "runs", where)
    if not isinstance(runs_obj, list) or not runs_obj:
        raise BikeoptInputError("runs", runs_obj, "a non-empty list of run entries", where)
    runs = tuple(_parse_run(r, i, where) for i, r in enumerate(runs_obj))
    seen: dict[str, int] = {}
    files: dict[str, int] = {}
    for i, r in enumerate(runs):
        if r.run_id in seen:
            raise BikeoptInputError(f"runs[{i}].run_id", r.run_id,
                                    f"a unique id (runs[{seen[r.run_id]}] has it too)", where)
        if r.file in files:
            raise BikeoptInputError(f"runs[{i}].file", r.file,
                                    f"a file of its own (runs[{files[r.file]}] uses it)", where)
        seen[r.run_id] = i
        files[r.file] = i
        if r.perturbation != kind:
            raise BikeoptInputError(f"runs[{i}].perturbation", r.perturbation,
                                    f"{kind!r} (the dataset kind)", where)
    truth = obj.get("truth")
    if truth is not None:
        truth = _relative_file(truth, "truth", where)
    description = obj.get("description", "")
    if not isinstance(description, str):
        raise BikeoptInputError("description", description, "a string", where)
    generator = obj.get("generator")
    if generator is not None and not isinstance(generator, dict):
        raise BikeoptInputError("generator", generator, "a JSON object", where)
    return Manifest(kind=kind, sample_rate=rate, channels=channels, runs=runs, truth=truth,
                    description=description, generator=generator)


def _parse_channels(value, kind: str, where: str) -> tuple:
    expected = units_for(kind)
    if not isinstance(value, list):
        raise BikeoptInputError("channels", value, "a list of {name, unit} objects", where)
    out = []
    for i, ch in enumerate(value):
        if not isinstance(ch, dict):
            raise BikeoptInputError(f"channels[{i}]", ch, "an object with 'name' and 'unit'",
                                    where)
        unknown = sorted(set(ch) - set(_CHANNEL_KEYS), key=str)
        if unknown:
            raise BikeoptInputError(f"channels[{i}]", unknown,
                                    f"only the keys {list(_CHANNEL_KEYS)}", where)
        for key in _CHANNEL_KEYS:
            _get(ch, key, where, f"channels[{i}].")
        out.append((_text(ch["name"], f"channels[{i}].name", where),
                    _text(ch["unit"], f"channels[{i}].unit", where)))
    names = [n for n, _ in out]
    missing = [c for c in COLUMNS if c not in names]
    extra = [n for n in names if n not in COLUMNS]
    dup = sorted({n for n in names if names.count(n) > 1})
    if missing or extra or dup:
        raise BikeoptInputError("channels", names, f"each of {list(COLUMNS)} once (missing "
                                f"{missing}, extra {extra}, repeated {dup})", where)
    for i, (name, unit) in enumerate(out):
        if unit != expected[name]:
            raise BikeoptInputError(f"channels[{i}].unit", unit,
                                    f"{expected[name]!r} for {name!r} in a {kind} dataset", where)
    return tuple(out)


def _parse_run(r, i: int, where: str) -> RunEntry:
    p = f"runs[{i}]."
    if not isinstance(r, dict):
        raise BikeoptInputError(f"runs[{i}]", r, "a run entry object", where)
    for key in _REQUIRED_RUN_KEYS:
        _get(r, key, where, p)
    unknown = sorted(set(r) - set(_REQUIRED_RUN_KEYS) - set(_OPTIONAL_RUN_KEYS))
    if unknown:
        raise BikeoptInputError(f"runs[{i}]", unknown, f"only the keys {list(_REQUIRED_RUN_KEYS)} "
                                f"and {list(_OPTIONAL_RUN_KEYS)}", where)
    run_id = _text(r["run_id"], p + "run_id", where)
    if not _RUN_ID.match(run_id):
        raise BikeoptInputError(p + "run_id", run_id, "letters, digits and _ . + - only "
                                "(it names files)", where)
    file = _relative_file(r["file"], p + "file", where)
    if PurePosixPath(file).suffix not in RUN_SUFFIXES:
        raise BikeoptInputError(p + "file", file, f"a file ending in one of {list(RUN_SUFFIXES)}",
                                where)
    n = r["n_samples"]
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise BikeoptInputError(p + "n_samples", n, "an integer >= 2", where)
    sha = r.get("sha256")
    if sha is not None and not (isinstance(sha, str) and re.fullmatch(r"[0-9a-f]{64}", sha)):
        raise BikeoptInputError(p + "sha256", sha, "64 lowercase hex digits", where)
    return RunEntry(run_id=run_id, file=file, rider=_text(r["rider"], p + "rider", where),
                    speed=_speed(r["speed"], p + "speed", where),
                    condition=_choice(r["condition"], p + "condition", CONDITIONS, where),
                    perturbation=_choice(r["perturbation"], p + "perturbation", PERTURBATIONS,
                                         where),
                    subset=_choice(r["subset"], p + "subset", SUBSETS, where),
                    n_samples=n, sha256=sha,
                    fingerprint=_fingerprint(r.get("fingerprint"), p + "fingerprint", where))


def _fingerprint(value, field: str, where: str) -> dict | None:
    """A run's fingerprint: every column once, three finite numbers each (RMS >= 0)."""
    if value is None:
        return None
    if not isinstance(value, dict) or sorted(value) != sorted(COLUMNS):
        raise BikeoptInputError(field, value if not isinstance(value, dict) else sorted(value),
                                f"an object with one [mean, rms, projection] per column "
                                f"{list(COLUMNS)}", where)
    for name in sorted(value):
        numbers = value[name]
        if not (isinstance(numbers, list) and len(numbers) == 3
                and all(not isinstance(x, bool) and isinstance(x, (int, float))
                        and math.isfinite(x) for x in numbers) and numbers[1] >= 0):
            raise BikeoptInputError(f"{field}.{name}", numbers, "[mean, rms, projection]: "
                                    "three finite numbers, rms >= 0", where)
    return {name: [float(x) for x in value[name]] for name in sorted(value)}
