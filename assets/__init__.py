"""MJCF assets, installed as the package ``safe_hri_env.assets``."""

from importlib.resources import files
from pathlib import Path


def asset_path(name: str) -> Path:
    """Filesystem path of an asset file shipped with the package."""
    path = Path(str(files(__name__).joinpath(name)))
    if not path.is_file():
        raise FileNotFoundError(f"asset {name!r} not found in {path.parent}")
    return path
