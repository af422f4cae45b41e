"""Personalized Neural Trees (chapter 6): learning from heterogeneous demonstrators.

A PNT infers a person embedding ω for every demonstrator, learns one tree over ``[s, ω]``,
and is discretized into a decision tree exported to the IR with ω as "embedding" inputs;
``person_policy`` (``icct.ir.specialize``) gives each person's own tree. Imports torch.
"""

from .adaptation import adapt_online, predict
from .datasets import Dataset, Person, make_dataset
from .evaluation import evaluate_heldout, predict_ir, split_person
from .model import PNT
from .posterior import Posterior, mutual_information_loss
from .to_ir import dataset_policy, person_policy, to_policy
from .training import PNTConfig, TrainedPNT, train_pnt

__all__ = [
    "PNT",
    "Dataset",
    "PNTConfig",
    "Person",
    "Posterior",
    "TrainedPNT",
    "adapt_online",
    "dataset_policy",
    "evaluate_heldout",
    "make_dataset",
    "mutual_information_loss",
    "person_policy",
    "predict",
    "predict_ir",
    "split_person",
    "to_policy",
    "train_pnt",
]
