"""Dataset building and loading: the only place that writes dataset items.

- :mod:`dvao.data.item`: the item file format (one safetensors file per example);
- :mod:`dvao.data.build_item`: one (volume, random TF, ground-truth AO) item, pure computation;
- :mod:`dvao.data.workers`: running item builds in this process or a pool of processes;
- :mod:`dvao.data.build`: a dataset folder of items, resumable, in parallel;
- :mod:`dvao.data.manifest`: the folder's manifest, rebuilt from its files;
- :mod:`dvao.data.distributed`: the workers on a Dask cluster;
- :mod:`dvao.data.dataset`: the split by volume, augmentation and the torch dataset.
"""

from dvao.data.build import build_dataset
from dvao.data.build_item import BuildConfig
from dvao.data.dataset import AODataset, Augmentation, augment, sample_augmentation, split_by_volume
from dvao.data.item import Item, read_item, read_item_meta, write_item
from dvao.data.manifest import read_manifest, rebuild_manifest

__all__ = [
    "AODataset",
    "Augmentation",
    "BuildConfig",
    "Item",
    "augment",
    "build_dataset",
    "read_item",
    "read_item_meta",
    "read_manifest",
    "rebuild_manifest",
    "sample_augmentation",
    "split_by_volume",
    "write_item",
]
