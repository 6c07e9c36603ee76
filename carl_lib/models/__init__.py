"""Small learned models: the numpy MLP file format, the torch training loop, the behavioural-cloning model."""
