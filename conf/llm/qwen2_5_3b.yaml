name: qwen2_5_3b
