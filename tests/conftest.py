import torch

# Small-tensor workloads are several times faster single-threaded on this machine
# (see shared/notes/torchrl-0.15.md §1); the library's entry points do the same.
torch.set_num_threads(1)
