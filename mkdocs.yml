site_name: epishell_jax
site_description: Differentiable, batched JAX solver for the mechanics of active epithelial shells
repo_url: https://github.com/epishell/epishell_jax
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Getting started: index.md
  - Steady shapes: steady.md
  - Branches and shape diagrams: branches.md
  - Dynamics: dynamics.md
  - Gradients and inverse design: design.md
  - Reproducing the paper: reproduce.md
  - Running on a cluster: cluster.md
  - Gallery: gallery.md
  - Results and files: results.md
  - The paper's equations in the code: equations.md
  - API reference: api.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            show_root_heading: true
            show_root_full_path: false
            show_source: false
            docstring_style: google
            show_signature_annotations: true
            separate_signature: true
markdown_extensions:
  - admonition
  - pymdownx.highlight
  - pymdownx.superfences
