"""Datasets: the on-disk format, generation over an executor, and loading for training."""

from learnheur.data.dataset import FORMAT, FORMAT_VERSION, Dataset, DatasetError, load_dataset, load_manifest
from learnheur.data.generation import generate, scenario_rng

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "Dataset",
    "DatasetError",
    "generate",
    "load_dataset",
    "load_manifest",
    "scenario_rng",
]
