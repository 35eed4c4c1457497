"""The second stage of the speech recogniser: which command, if any, an utterance is, as probabilities.

Two models over five classes (the four commands and "none"), a multinomial logistic model
(:class:`LogisticModel`) and a network with one hidden layer of tanh units (:class:`NeuralModel`), read the
utterance's sound (``speech_features``: its cepstrum resampled to a fixed length) and what pocketsphinx
made of it (the command grammar's best word and its two log-likelihood ratios per frame, against the
free phone loop and against the dictionary's near words). pocketsphinx's en-us model alone hears
espeak-ng's "left" as "lift" and its "go" as "no" or "so", so thresholds on its ratios that keep the near
words out keep most commands out too; the models weigh the same evidence together with the sound itself.
The bundled classifier is the logistic model. :class:`CombinedModel` is a fixed combination of the two
(the mean of their probabilities, or the least: both must agree). On the tuning set's voices and words
held out of training the mean recognised the most commands within the false-command budget
(``python -m bench.speech_tuning --compare``), but on the benchmark it did worse on the issue's goal than
the bundled logistic model, so it is there to be fitted (``--write --model mean``), not bundled.

It is trained by ``python -m bench.speech_tuning --write`` on the tuning set only (other voices, rates,
words and noise than the benchmark's) and written to ``speech_classifier_weights.py``, a Python module
so that it is bundled with the package like any other source; :func:`load_model` reads every kind.

>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> x = np.concatenate([rng.normal(0, 1, (50, 3)), rng.normal(3, 1, (50, 3))])
>>> model = NeuralModel.fit(x, np.repeat([0, 4], 50), hidden=4, penalty=1.0)
>>> p = model.probabilities(np.array([[0.0, 0.0, 0.0], [3.0, 3.0, 3.0]]))
>>> p.shape, bool(p[0, 0] > 0.9), bool(p[1, 4] > 0.9)
((2, 5), True, True)
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

CLASSES = ("left", "right", "stop", "go", None)
NONE = len(CLASSES) - 1
RATIO_LIMIT = 30.0              # per-frame ratios beyond this say no more (and -inf says "no command")


class Classifier(Protocol):
    """What the recogniser asks of a model: each class's probability for each row of features."""

    def probabilities(self, x: np.ndarray) -> np.ndarray: ...

    def to_source(self, header: str) -> str: ...


def decoder_features(best: str | None, llr_phone: float, llr_near: float) -> np.ndarray:
    """pocketsphinx's view as 12 numbers: per command, whether it was the grammar's best and its ratios."""
    features = np.zeros(3 * NONE)
    if best in CLASSES[:NONE]:
        k = CLASSES.index(best)
        features[3 * k:3 * k + 3] = (1.0, np.clip(llr_phone, -RATIO_LIMIT, RATIO_LIMIT),
                                     np.clip(llr_near, -RATIO_LIMIT, RATIO_LIMIT))
    return features


def verdict_features(audio: np.ndarray, best: str | None, llr_phone: float, llr_near: float) -> np.ndarray:
    """What the classifier reads of one utterance: its sound and pocketsphinx's decodes of it."""
    from input_plugins.plugins.speech_features import utterance_features
    return np.concatenate([utterance_features(audio), decoder_features(best, llr_phone, llr_near)])


@dataclass(frozen=True)
class LogisticModel:
    """Softmax regression on standardised features: ``probabilities(x)[i, k]`` for class ``CLASSES[k]``."""
    mean: np.ndarray
    scale: np.ndarray
    weights: np.ndarray         # features × classes
    bias: np.ndarray            # classes

    @classmethod
    def fit(cls, x: np.ndarray, labels: np.ndarray, penalty: float) -> LogisticModel:
        """Maximum likelihood with an L2 ``penalty`` on the weights (scipy's L-BFGS), each class weighing
        as much as any other however many examples it has (the tuning set holds far more words that are
        no command than commands)."""
        from scipy.optimize import minimize
        labels = np.asarray(labels, dtype=int)
        mean, scale, z, onehot, weight = _training_set(x, labels)
        n, d = z.shape
        k = len(CLASSES)

        def loss(theta: np.ndarray) -> tuple[float, np.ndarray]:
            w, b = theta[:d * k].reshape(d, k), theta[d * k:]
            p = _softmax(z @ w + b)
            value = -(weight * np.log(p[np.arange(n), labels] + 1e-12)).sum() / n + penalty / 2 * (w ** 2).sum() / n
            g = (p - onehot) * weight[:, None] / n
            return float(value), np.concatenate([(z.T @ g + penalty * w / n).ravel(), g.sum(axis=0)])

        theta = minimize(loss, np.zeros(d * k + k), jac=True, method="L-BFGS-B", options={"maxiter": 1000}).x
        return cls(mean, scale, theta[:d * k].reshape(d, k), theta[d * k:])

    def probabilities(self, x: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        if x.shape[1] != len(self.mean):
            raise ValueError(f"speech: the classifier takes {len(self.mean)} features, not {x.shape[1]}; "
                             "re-fit it with `python -m bench.speech_tuning --write`")
        return _softmax(((x - self.mean) / self.scale) @ self.weights + self.bias)

    def to_source(self, header: str) -> str:
        """The model as a Python module (``header`` is its docstring), loaded back by :func:`load_model`."""
        return (f'"""{header}"""\n\n'
                f"SHAPE = {tuple(self.weights.shape)!r}\n"
                f"MEAN = {_rows(self.mean)}\nSCALE = {_rows(self.scale)}\n"
                f"WEIGHTS = {_rows(self.weights)}\nBIAS = {_rows(self.bias)}\n")


def _training_set(x: np.ndarray, labels: np.ndarray) -> tuple[np.ndarray, ...]:
    """What both models fit on: the features' mean and scale, the standardised features, the labels one-hot and
    each example's class weight."""
    x = np.asarray(x, dtype=np.float64)
    mean, scale = x.mean(axis=0), x.std(axis=0) + 1e-6
    return mean, scale, (x - mean) / scale, np.eye(len(CLASSES))[labels], _class_weights(labels)


def _class_weights(labels: np.ndarray) -> np.ndarray:
    """Each example's weight so that every class weighs as much as any other however many examples it has
    (the tuning set holds far more words that are no command than commands)."""
    counts = np.bincount(labels, minlength=len(CLASSES)).astype(np.float64)
    return np.asarray((len(labels) / (np.count_nonzero(counts) * np.maximum(counts, 1.0)))[labels])


@dataclass(frozen=True)
class NeuralModel:
    """One hidden layer of tanh units on standardised features, a softmax over the classes:
    ``probabilities(x)[i, k]`` for class ``CLASSES[k]``."""
    mean: np.ndarray
    scale: np.ndarray
    hidden_weights: np.ndarray  # features × hidden units
    hidden_bias: np.ndarray     # hidden units
    weights: np.ndarray         # hidden units × classes
    bias: np.ndarray            # classes

    @classmethod
    def fit(cls, x: np.ndarray, labels: np.ndarray, hidden: int, penalty: float, seed: int = 0,
            max_iterations: int = 500) -> NeuralModel:
        """Maximum likelihood with an L2 ``penalty`` on both layers' weights (scipy's L-BFGS from a
        random start drawn with ``seed``), each class weighing as much as any other."""
        from scipy.optimize import minimize
        labels = np.asarray(labels, dtype=int)
        mean, scale, z, onehot, weight = _training_set(x, labels)
        n, d = z.shape
        k = len(CLASSES)
        shapes = [(d, hidden), (hidden,), (hidden, k), (k,)]
        cuts = np.cumsum([math.prod(shape) for shape in shapes])[:-1]

        def unpack(theta: np.ndarray) -> list[np.ndarray]:
            return [part.reshape(shape) for part, shape in zip(np.split(theta, cuts), shapes, strict=True)]

        def loss(theta: np.ndarray) -> tuple[float, np.ndarray]:
            w1, b1, w2, b2 = unpack(theta)
            h = np.tanh(z @ w1 + b1)
            p = _softmax(h @ w2 + b2)
            value = -(weight * np.log(p[np.arange(n), labels] + 1e-12)).sum() / n \
                + penalty / 2 * ((w1 ** 2).sum() + (w2 ** 2).sum()) / n
            g = (p - onehot) * weight[:, None] / n
            gh = (g @ w2.T) * (1.0 - h ** 2)
            return float(value), np.concatenate([(z.T @ gh + penalty * w1 / n).ravel(), gh.sum(axis=0),
                                                 (h.T @ g + penalty * w2 / n).ravel(), g.sum(axis=0)])

        rng = np.random.default_rng(seed)
        start = np.concatenate([rng.normal(0.0, 1.0 / math.sqrt(d), d * hidden), np.zeros(hidden),
                                rng.normal(0.0, 1.0 / math.sqrt(hidden), hidden * k), np.zeros(k)])
        theta = minimize(loss, start, jac=True, method="L-BFGS-B", options={"maxiter": max_iterations}).x
        return cls(mean, scale, *unpack(theta))

    def probabilities(self, x: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        if x.shape[1] != len(self.mean):
            raise ValueError(f"speech: the classifier takes {len(self.mean)} features, not {x.shape[1]}; "
                             "re-fit it with `python -m bench.speech_tuning --write`")
        hidden = np.tanh(((x - self.mean) / self.scale) @ self.hidden_weights + self.hidden_bias)
        return _softmax(hidden @ self.weights + self.bias)

    def to_source(self, header: str) -> str:
        """The model as a Python module (``header`` is its docstring), loaded back by :func:`load_model`."""
        return (f'"""{header}"""\n\nKIND = "neural"\n'
                f"SHAPE = {tuple(self.hidden_weights.shape) + (self.weights.shape[1],)!r}\n"
                f"MEAN = {_rows(self.mean)}\nSCALE = {_rows(self.scale)}\n"
                f"HIDDEN_WEIGHTS = {_rows(self.hidden_weights)}\nHIDDEN_BIAS = {_rows(self.hidden_bias)}\n"
                f"WEIGHTS = {_rows(self.weights)}\nBIAS = {_rows(self.bias)}\n")


def _rows(a: np.ndarray) -> str:
    values = [repr(float(f"{v:.6g}")) for v in np.ravel(a)]
    lines = [", ".join(values[i:i + 8]) for i in range(0, len(values), 8)]
    return "[\n    " + ",\n    ".join(lines) + ",\n]"


def _softmax(scores: np.ndarray) -> np.ndarray:
    scores = scores - scores.max(axis=1, keepdims=True)
    e = np.exp(scores)
    return np.asarray(e / e.sum(axis=1, keepdims=True))


# How a combination reads its parts' probabilities: their mean, or the least of them (every part must give a
# command at least the threshold: both must agree).
RULES = {"mean": lambda p: np.mean(p, axis=0), "least": lambda p: np.min(p, axis=0)}


@dataclass(frozen=True)
class CombinedModel:
    """A fixed combination of models' probabilities (nothing of it is fitted but its parts): their mean, or
    for ``rule="least"`` the least each class is given by any part, so that a command passes its threshold
    only when every part agrees.

    >>> rng = np.random.default_rng(0)
    >>> x = np.concatenate([rng.normal(0, 1, (50, 3)), rng.normal(3, 1, (50, 3))])
    >>> labels = np.repeat([0, 4], 50)
    >>> parts = (LogisticModel.fit(x, labels, penalty=1.0), NeuralModel.fit(x, labels, hidden=4, penalty=1.0))
    >>> origin = np.zeros((1, 3))
    >>> p = CombinedModel(parts).probabilities(origin)
    >>> bool(np.allclose(p, (parts[0].probabilities(origin) + parts[1].probabilities(origin)) / 2))
    True
    >>> least = CombinedModel(parts, "least").probabilities(origin)
    >>> bool((least <= parts[0].probabilities(origin)).all() and (least <= parts[1].probabilities(origin)).all())
    True
    """
    parts: tuple[LogisticModel | NeuralModel, ...]
    rule: str = "mean"

    def __post_init__(self) -> None:
        if self.rule not in RULES:
            raise ValueError(f"speech: no combination rule {self.rule!r}; the rules are {sorted(RULES)}")

    def probabilities(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(RULES[self.rule](np.array([part.probabilities(x) for part in self.parts])))

    def to_source(self, header: str) -> str:
        """The parts' modules in one, each name prefixed with ``PART<i>_``; loaded back by :func:`load_model`."""
        text = f'"""{header}"""\n\nKIND = "combined"\nRULE = {self.rule!r}\nPARTS = {len(self.parts)}\n'
        for i, part in enumerate(self.parts):
            body = part.to_source("").split("\n", 2)[2]            # without its (empty) docstring
            text += "".join(f"PART{i}_{line}\n" if line[:1].isupper() else f"{line}\n"
                            for line in body.rstrip("\n").split("\n"))
        return text


def load_model() -> LogisticModel | NeuralModel | CombinedModel | None:
    """The bundled model, or None before the first ``python -m bench.speech_tuning --write``."""
    try:
        from input_plugins.plugins import speech_classifier_weights as stored
    except ImportError:
        return None
    return _from_values(vars(stored))     # either kind's names: the module holds one of them


def _from_values(values: dict[str, Any]) -> LogisticModel | NeuralModel | CombinedModel:
    damaged = ValueError("speech: speech_classifier_weights.py is damaged (its shape does not match its weights); "
                         "re-fit it with `python -m bench.speech_tuning --write`")
    if values.get("KIND") == "combined":
        parts = []
        for i in range(int(values["PARTS"])):
            prefix = f"PART{i}_"
            part = _from_values({k[len(prefix):]: v for k, v in values.items() if k.startswith(prefix)})
            if isinstance(part, CombinedModel):
                raise damaged
            parts.append(part)
        return CombinedModel(tuple(parts), str(values["RULE"]))
    shape = tuple(values["SHAPE"])
    mean, scale, weights, bias = (np.array(values[name]) for name in ("MEAN", "SCALE", "WEIGHTS", "BIAS"))
    if values.get("KIND", "logistic") == "neural":
        features, hidden, classes = shape
        hidden_weights, hidden_bias = np.array(values["HIDDEN_WEIGHTS"]), np.array(values["HIDDEN_BIAS"])
        if classes != len(CLASSES) or hidden_weights.size != features * hidden or weights.size != hidden * classes \
                or mean.size != features:
            raise damaged
        return NeuralModel(mean, scale, hidden_weights.reshape(features, hidden), hidden_bias,
                           weights.reshape(hidden, classes), bias)
    if math.prod(shape) != weights.size or shape[1] != len(CLASSES):
        raise damaged
    return LogisticModel(mean, scale, weights.reshape(shape), bias)
