"""The second stage of the speech recogniser: which command, if any, an utterance is, as probabilities.

A multinomial logistic model over five classes (the four commands and "none") reads the utterance's
sound (``speech_features``: its cepstrum resampled to a fixed length) and what pocketsphinx made of it
(the command grammar's best word and its two log-likelihood ratios per frame, against the free phone
loop and against the dictionary's near words). pocketsphinx's en-us model alone hears espeak-ng's "left"
as "lift" and its "go" as "no" or "so", so thresholds on its ratios that keep the near words out keep
most commands out too; the model weighs the same evidence together with the sound itself.

It is trained by ``python -m bench.speech_tuning --write`` on the tuning set only (other voices, rates,
words and noise than the benchmark's) and written to ``speech_classifier_weights.py``, a Python module
so that it is bundled with the package like any other source.

>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> x = np.concatenate([rng.normal(0, 1, (50, 3)), rng.normal(3, 1, (50, 3))])
>>> model = LogisticModel.fit(x, np.repeat([0, 4], 50), penalty=1.0)
>>> p = model.probabilities(np.array([[0.0, 0.0, 0.0], [3.0, 3.0, 3.0]]))
>>> p.shape, bool(p[0, 0] > 0.9), bool(p[1, 4] > 0.9)
((2, 5), True, True)
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

CLASSES = ("left", "right", "stop", "go", None)
NONE = len(CLASSES) - 1
RATIO_LIMIT = 30.0              # per-frame ratios beyond this say no more (and -inf says "no command")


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
        x = np.asarray(x, dtype=np.float64)
        labels = np.asarray(labels, dtype=int)
        mean, scale = x.mean(axis=0), x.std(axis=0) + 1e-6
        z = (x - mean) / scale
        n, d = z.shape
        k = len(CLASSES)
        onehot = np.eye(k)[labels]
        counts = np.bincount(labels, minlength=k).astype(np.float64)
        weight = (n / (np.count_nonzero(counts) * np.maximum(counts, 1.0)))[labels]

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
        def rows(a: np.ndarray) -> str:
            values = [repr(float(f"{v:.6g}")) for v in np.ravel(a)]
            lines = [", ".join(values[i:i + 8]) for i in range(0, len(values), 8)]
            return "[\n    " + ",\n    ".join(lines) + ",\n]"
        return (f'"""{header}"""\n\n'
                f"SHAPE = {tuple(self.weights.shape)!r}\n"
                f"MEAN = {rows(self.mean)}\nSCALE = {rows(self.scale)}\n"
                f"WEIGHTS = {rows(self.weights)}\nBIAS = {rows(self.bias)}\n")


def _softmax(scores: np.ndarray) -> np.ndarray:
    scores = scores - scores.max(axis=1, keepdims=True)
    e = np.exp(scores)
    return np.asarray(e / e.sum(axis=1, keepdims=True))


def load_model() -> LogisticModel | None:
    """The bundled model, or None before the first ``python -m bench.speech_tuning --write``."""
    try:
        from input_plugins.plugins import speech_classifier_weights as stored
    except ImportError:
        return None
    shape = tuple(stored.SHAPE)
    if math.prod(shape) != len(stored.WEIGHTS) or shape[1] != len(CLASSES):
        raise ValueError("speech: speech_classifier_weights.py is damaged (its shape does not match its weights); "
                         "re-fit it with `python -m bench.speech_tuning --write`")
    return LogisticModel(np.array(stored.MEAN), np.array(stored.SCALE),
                         np.array(stored.WEIGHTS).reshape(shape), np.array(stored.BIAS))
