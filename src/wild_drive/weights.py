"""Pretrained weights live on local disk only: nothing is downloaded at run time."""


class MissingWeightsError(FileNotFoundError):
    """A config names a pretrained model whose files are not on this machine. The message names the
    expected path and how to get the files; every component raises this (or a subclass), never a
    silent random init."""
