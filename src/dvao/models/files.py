"""The file names of a model folder, shared by both kinds (:mod:`dvao.models`,
:mod:`dvao.models.folder`)."""

WEIGHTS_FILE = "model.safetensors"
"""A model folder's weights (safetensors)."""
CONFIG_FILE = "config.json"
"""A model folder's config (JSON); a training run folder's config has the same name."""
