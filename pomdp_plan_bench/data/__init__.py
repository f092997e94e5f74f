"""Offline data: dataset cards, collection into Minari datasets, and the window sampler."""
