name: moroformer
