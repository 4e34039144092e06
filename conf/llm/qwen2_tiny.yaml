name: qwen2_tiny
