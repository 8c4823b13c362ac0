"""Import and export of body models: URDF, bioMod (biorbd) and yeadon measurements.

Every importer returns an :class:`~generator.model.tree.ImportResult`: the
model as a TOML-ready dictionary, the validated :class:`~generator.model.Model`
and the list of warnings (what the source had that spacegen does not use).
Every exporter returns the file text and its warnings.  See docs/interop.md.

- :mod:`.formats`: ``import_file`` and ``export_model``, one entry for every format;
- :mod:`.urdf`: ``import_urdf``, ``export_urdf`` (xml.etree);
- :mod:`.biomod`: ``import_biomod`` (own parser), ``export_biomod``;
- :mod:`.biorbd`: the conversions between our trunk state and biorbd's root
  coordinates, and biorbd's free-floating dynamics;
- :mod:`.yeadon_import`: ``import_yeadon`` (through the yeadon package);
- :mod:`.pinocchio`, :mod:`.pin_urdf`: Pinocchio models, for the cross-checks and benchmarks.

The ``spacegen import`` and ``spacegen export`` subcommands are in :mod:`generator.cli.interop`.
"""
