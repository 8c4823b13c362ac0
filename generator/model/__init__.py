"""The model layer: the typed model, its file format and validation, the chain's
per-body matrices, locking joints, and building models in code.

- :mod:`~generator.model.format`: the immutable :class:`Model` and the rules of its fields;
- :mod:`~generator.model.chain`: per-body 4x4 matrices for numbers or symbols;
- :mod:`~generator.model.load`: TOML text or dicts to a validated Model;
- :mod:`~generator.model.tree`, :mod:`~generator.model.names`: building models in code (importers, lock);
- :mod:`~generator.model.lock`: joints held fixed;
- :mod:`~generator.model.random_tree`: seeded random trees for tests and benchmarks.
"""

from generator.model.chain import MassSummary, mass_summary
from generator.model.format import (
    BUNDLED_MODELS,
    C_KEYWORDS,
    DEFAULT_GRAVITY,
    DEFAULT_MODEL,
    MAX_ABS,
    MAX_MODEL_NAME,
    MAX_NAME,
    Body,
    Joint,
    Model,
    check_inertia,
    check_model_name,
)
from generator.model.load import (
    bundled_model_path,
    load_model,
    load_model_text,
    model_file,
    model_from_dict,
    parameter_problems,
)

__all__ = [
    "BUNDLED_MODELS", "C_KEYWORDS", "DEFAULT_GRAVITY", "DEFAULT_MODEL", "MAX_ABS", "MAX_MODEL_NAME", "MAX_NAME",
    "Body", "Joint", "MassSummary", "Model", "bundled_model_path", "check_inertia", "check_model_name", "load_model",
    "load_model_text", "mass_summary", "model_file", "model_from_dict", "parameter_problems",
]
