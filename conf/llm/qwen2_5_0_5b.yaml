name: qwen2_5_0_5b
