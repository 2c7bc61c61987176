"""Where profiles, models and saved commands live: in a checkout, the repository root; in an installed
wheel, the package's `_data` folder (the wheel build copies them there)."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path


@lru_cache(maxsize=1)
def data_root() -> Path:
    """The folder holding `profiles/`, `models/` and `commands/`."""
    package = Path(__file__).resolve().parent
    for root in (package / "_data", package.parent):
        if (root / "profiles").is_dir() and (root / "models").is_dir():
            return root
    raise FileNotFoundError(f"quadcal data (profiles/, models/) not found next to {package}")


def known_profiles() -> list[str]:
    """Names of the profiles shipped in `profiles/`."""
    return sorted(p.stem for p in (data_root() / "profiles").glob("*.yaml"))


def resolve_model_file(ref: str) -> Path:
    """A scene/model file: a path as given if it exists, else relative to the data root (models/...)."""
    from quadcal.errors import InputError

    for candidate in (Path(ref), data_root() / ref, data_root() / "models" / ref):
        if candidate.is_file():
            return candidate
    raise InputError(f"model file not found: {ref} (looked in the working folder and {data_root() / 'models'})")
