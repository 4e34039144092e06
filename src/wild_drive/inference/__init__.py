"""Inference a user runs: decoding and quantisation switched at load time, stage timings, ``predict``'s inputs and
figures, and the runtime benchmark (``python -m wild_drive.predict``, ``python -m wild_drive.bench``)."""
