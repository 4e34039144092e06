"""Training and evaluation: LightningModules for the two phases, the datamodule, ``train(cfg)``."""
