"""What runs around the product: the paper's experiments, the safety Monte Carlo, the
benchmarks, the headless demo."""
