name: tiny_cnn
