"""Training-time augmentations: label-aware transforms with the corruptions' call contract
(``transform(sample, seed=int) -> new sample``); see ``wild_drive.data.dataset.build_transforms``."""
