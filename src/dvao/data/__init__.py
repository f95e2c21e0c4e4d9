"""Dataset building and loading: the only place that writes dataset items.

- :mod:`dvao.data.item`: the item file format (one safetensors file per example);
- :mod:`dvao.data.build`: (volume, random TF, ground-truth AO) items, resumable, in parallel;
- :mod:`dvao.data.distributed`: the same on a Dask cluster;
- :mod:`dvao.data.dataset`: the split by volume, augmentation and the torch dataset.
"""

from dvao.data.build import BuildConfig, build_dataset, read_manifest, rebuild_manifest
from dvao.data.dataset import AODataset, Augmentation, augment, sample_augmentation, split_by_volume
from dvao.data.item import Item, read_item, read_item_meta, write_item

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
