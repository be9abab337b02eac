"""The scenes shipped inside the package (scenes/ of the repository),
addressable by the stem of their TOML file: `python -m clrender render star`."""

from pathlib import Path
import tomllib

from .errors import ClrenderError
from .resources import source_dir

DEFAULT_SCENE = "showcase"


def shipped_scenes():
    """{name: path} of every shipped TOML scene, by name."""
    return dict(sorted((path.stem, path) for path in source_dir("scenes").rglob("*.toml")))


def summary(path):
    """One line on what a scene file asks for: type and estimator."""
    try:
        renderer = tomllib.loads(Path(path).read_text(encoding="utf-8")).get("renderer", {})
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return "unreadable"
    kind = renderer.get("type", "?")
    if kind == "direct":
        return f"direct, samplingStrategy {renderer.get('samplingStrategy', 'bsdf')}"
    default = "controlVariates" if renderer.get("realtime") else "area"     # as settings.validate
    parts = [f"{kind}, method {renderer.get('method', default)}"]
    if renderer.get("bonus"):
        parts.append("Phong lobe")
    if renderer.get("realtime"):
        parts.append("real-time")
    return ", ".join(parts)


def resolve_scene(spec):
    """A scene argument: an existing file, else the name of a shipped scene
    (None: the default scene)."""
    if spec is None:
        spec = DEFAULT_SCENE
    path = Path(spec)
    if path.is_file() or path.suffix.lower() == ".toml" or len(path.parts) > 1:
        return path
    scenes = shipped_scenes()
    if spec in scenes:
        return scenes[spec]
    import difflib
    close = difflib.get_close_matches(spec, list(scenes), n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    raise ClrenderError(f"no scene file and no shipped scene by that name{hint} "
                        "(`python -m clrender scenes` lists them)", spec)
