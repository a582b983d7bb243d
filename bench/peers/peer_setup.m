## [DIR, OUT] = peer_setup (): the scratch directory given on the command line of a peer
## script (bench/peers/side_by_side.sh) and DIR/octave.tsv opened for appending; loads the
## control package.
function [dir, out] = peer_setup ()
  pkg load control;
  args = argv ();
  if (numel (args) < 1)
    error ("peer scripts take the directory of the models: octave-cli SCRIPT DIR");
  endif
  dir = args{1};
  out = fopen (fullfile (dir, "octave.tsv"), "a");
  if (out < 0)
    error ("cannot append to %s", fullfile (dir, "octave.tsv"));
  endif
endfunction
