## octave-cli peer_care.m DIR: Octave's care (control package, SLICOT SB02OD/SB02MD) on the
## Riccati problems bench_control wrote to DIR (care-N.bin: A, B, Q, R), best of 5
## (n <= 100), 2 (n <= 400) or 1 call. Appends "care N<TAB>SECONDS" to DIR/octave.tsv and
## prints the normalised residual ‖AᵀX + XA − XBR⁻¹BᵀX + Q‖_F / ‖X‖_F of its solution.
addpath (fileparts (mfilename ("fullpath")));
[dir, out] = peer_setup ();
files = glob (fullfile (dir, "care-*.bin"));
cases = {};
for k = 1:numel (files)
  tok = regexp (files{k}, 'care-(\w+)-(\d+)\.bin$', "tokens");
  if (! isempty (tok))
    cases(end + 1, :) = {tok{1}{1}, str2double(tok{1}{2})};
  endif
endfor
[~, order] = sort (cell2mat (cases(:, 2)));
for c = order'
  kind = cases{c, 1};
  n = cases{c, 2};
  M = read_matrices (fullfile (dir, sprintf ("care-%s-%d.bin", kind, n)));
  [A, B, Q, R] = deal (M{:});
  reps = 1 + 4 * (n <= 100) + (n > 100 && n <= 400);
  [t, X] = best_of (reps, @() care (A, B, Q, R));
  res = norm (A' * X + X * A - X * B * (R \ B') * X + Q, "fro") / norm (X, "fro");
  printf ("octave care %-6s n = %5d: %9.3f s, residual %.2g\n", kind, n, t, res);
  fflush (stdout);
  fprintf (out, "care %s %d\t%.6g\n", kind, n, t);
endfor
fclose (out);
