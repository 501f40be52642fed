"""The training loop's data source over dataset folders (see :mod:`.torch_dataset`)."""

from .torch_dataset import DatasetSource

__all__ = ["DatasetSource"]
