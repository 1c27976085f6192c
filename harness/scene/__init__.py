"""The scene: one TOML file that says everything about one run."""
from .derived import ContactParameters, contact_parameters, report
from .loader import BUILTIN, dumps, load
from .model import SECTIONS, Scene

__all__ = ["BUILTIN", "ContactParameters", "SECTIONS", "Scene", "contact_parameters",
           "dumps", "load", "report"]
