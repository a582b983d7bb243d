## octave-cli peer_reduction.m DIR: Octave's control package (SLICOT AB13AD through hsvd,
## AB09ID through btamodred, square-root method) on the models bench_reduction wrote to
## DIR (modal-N.bin, rotated-N.bin: A, B, C, D), timed like ours (best of 3 for n <= 400,
## of 2 up to 2000, else one call). Appends "CASE<TAB>SECONDS" lines to DIR/octave.tsv and prints the
## largest difference between Octave's HSVs and ours (DIR/*-N-hsv.bin) relative to σ₁.
addpath (fileparts (mfilename ("fullpath")));
[dir, out] = peer_setup ();
for model = {"modal", "rotated"}
  files = glob (fullfile (dir, [model{1} "-*.bin"]));
  sizes = [];
  for k = 1:numel (files)
    tok = regexp (files{k}, [model{1} '-(\d+)\.bin$'], "tokens");
    if (! isempty (tok))
      sizes(end + 1) = str2double (tok{1}{1});
    endif
  endfor
  for n = sort (sizes)
    M = read_matrices (fullfile (dir, sprintf ("%s-%d.bin", model{1}, n)));
    sys = ss (M{1}, M{2}, M{3}, M{4});
    reps = 1 + (n <= 2000) + (n <= 400);
    [t_hsv, hsv] = best_of (reps, @() hsvd (sys));
    [t_bt, red] = best_of (reps, @() btamodred (sys, 20, "method", "sr"));
    ours = read_matrices (fullfile (dir, sprintf ("%s-%d-hsv.bin", model{1}, n))){1};
    k = min (numel (ours), numel (hsv));
    diff = max (abs (sort (hsv(:), "descend")(1:k) - ours(1:k))) / ours(1);
    printf ("octave %-8s n = %5d: hsvd %9.3f s, btamodred %9.3f s (order %d); max |HSV - ours| / sigma_1 = %.2g\n",
            model{1}, n, t_hsv, t_bt, size (red.a, 1), diff);
    fflush (stdout);
    fprintf (out, "hsv %s %d\t%.6g\nbt20 %s %d\t%.6g\n", model{1}, n, t_hsv, model{1}, n, t_bt);
    fprintf (out, "hsvdiff %s %d\t%.3g\n", model{1}, n, diff);
    hinf_file = fullfile (dir, sprintf ("%s-%d-hinf.bin", model{1}, n));
    if (exist (hinf_file, "file"))
      ## Our reduce request also reports the H∞ error of the truncation (on its grid of 200
      ## frequencies and the poles): Octave's counterpart is norm (G - G_r, inf) (SLICOT
      ## AB13DD, to its default tolerance), after the truncation.
      [t_err, hinf] = best_of (1 + (n <= 400), @() norm (sys - red, inf));
      ours_hinf = read_matrices (hinf_file){1};
      printf ("octave %-8s n = %5d: btamodred + norm (G - G_r, inf) %9.3f s; H-inf error %.6g, ours %.6g (ours / Octave - 1 = %.2g)\n",
              model{1}, n, t_bt + t_err, hinf, ours_hinf, ours_hinf / hinf - 1);
      fflush (stdout);
      fprintf (out, "bt20+err %s %d\t%.6g\n", model{1}, n, t_bt + t_err);
      fprintf (out, "hinfdiff %s %d\t%.3g\n", model{1}, n, ours_hinf / hinf - 1);
    endif
  endfor
endfor
fclose (out);
