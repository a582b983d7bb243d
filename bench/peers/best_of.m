## [SECONDS, OUT] = best_of (REPS, F): the shortest wall-clock time of REPS calls of F
## (a function handle of no arguments) and the result of the last call.
function [seconds, out] = best_of (reps, f)
  seconds = Inf;
  for k = 1:reps
    t0 = tic;
    out = f ();
    seconds = min (seconds, toc (t0));
  endfor
endfunction
