"""Qualisys QTM: ``codec`` (RT protocol packets), ``source`` (``marker_source`` with ``source: qualisys``) and
``twin`` (a QTM RT server on 127.0.0.1 streaming a simulated walk)."""
