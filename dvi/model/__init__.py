"""The D-VAE (torch): diffusion-map encoder with an orthonormal code, random-walk covariance head, decoder.

API: `dvi.model.train` (TrainConfig, train -> TrainedModel with .encode / .decode),
`dvi.model.io` (save_model, load_model), `dvi.model.embed` (embed, quality,
embedding_figure), `dvi.model.dvae` (modules and loss terms). See docs/model.md.
"""
