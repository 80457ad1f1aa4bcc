import torch
from torch import nn


def tiny_model():
    torch.manual_seed(0)
    return nn.Sequential(nn.Linear(4, 16), nn.Tanh(), nn.Linear(16, 1))


def tiny_data(n=64):
    g = torch.Generator().manual_seed(1)
    x = torch.randn(n, 4, generator=g)
    y = (x[:, :1] * 2 - x[:, 1:2]).sin()
    return (x, y)


def tiny_loss(model, batch):
    x, y = batch
    return ((model(x) - y) ** 2).mean()
