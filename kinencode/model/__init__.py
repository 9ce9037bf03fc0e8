"""What is learned and judged: the encoder ε̂, blending with the w̃ table, human ranges, the bundle, evaluation."""
