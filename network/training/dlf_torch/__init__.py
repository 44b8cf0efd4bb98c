"""PyTorch reference implementation of DeepLiDARFlow (see network/FORMAT.md and
shared/design/reference-network.md)."""
