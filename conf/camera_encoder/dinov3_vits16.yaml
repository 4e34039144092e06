# DINOv3 ViT-S/16 distilled (21.6 M), frozen (paper section V-B). The weights are never downloaded:
# put timm's model.safetensors of timm/vit_small_patch16_dinov3.lvd1689m in this folder (or the HF
# cache, weights: null). init: random is for shape tests / benchmarks only.
name: dinov3_vits16
out_dim: ${model_dim}
weights: ${paths.weights_dir}/vit_small_patch16_dinov3.lvd1689m
init: pretrained
frozen: true
