name: qformer
