# The story of the Magupta Empire, in nine tablets. Written for this project.
schema: 1
tablets:
  - number: 1
    title: The Island Remembers
    text: >-
      Long before any map was drawn, the Magupta lived here. They were not a people of war. They built with
      patience, one stone each day, and said that a mountain is only many small stones that did not give up.
      You have found their first mark. The island has been waiting for someone to listen.
  - number: 2
    title: The People of the Tide
    text: >-
      The Magupta rose with the sun and walked the beach at low tide, gathering shells for the temple. Every
      shell was a promise kept. Children learned to count by them, elders to remember. Whoever brought shells
      to the temple for a full moon was called a Keeper of the Tide.
  - number: 3
    title: The Gold of Morning
    text: >-
      Gold meant little to them as wealth. They pressed it into coins to mark a journey made: each coin a walk
      to the far side of the island and back. The richest family was the one whose feet had carried it the
      furthest, and they were honoured at every feast.
  - number: 4
    title: The Temple in the Hill
    text: >-
      Deep in the hill they carved the Temple of Magupta, a long tunnel that led to a bright room at its heart.
      The path was uneven and the ceiling old, so the priests walked it every day to keep it alive. It was
      said that the temple only stands while someone keeps walking it.
  - number: 5
    title: Cronos of the Cliff
    text: >-
      On the northern cliff sleeps Cronos, a giant of stone whose face looks out to sea. The Magupta climbed
      his face to reach the eagles' ledge, one handhold at a time, resting between each reach. Those who
      rushed fell back; those who breathed and let their shoulders drop reached the top.
  - number: 6
    title: The Three Wind Gods
    text: >-
      Three gods lived in the wind: the Nodding One, who bows to the sea, the Watcher, who turns to see both
      shores, and the Listener, who tilts an ear to the sky. The Magupta built stone pipes on the beach and
      played the gods' songs by moving as they did. A song sung with the whole body pleased them most.
  - number: 7
    title: The Long Stillness
    text: >-
      A season came when the people grew tired. They stopped walking the temple, stopped climbing, stopped
      playing the pipes. Their backs grew stiff and their necks would not turn. The tunnel began to crumble,
      and the wind fell silent. The sun mask on the temple door was the last thing still shining.
  - number: 8
    title: The Return of Movement
    text: >-
      A girl named Ilu began again, a little each day. Some days she could do less than the day before, and
      she came back anyway. Others followed her. The pipes sang, the cliff was climbed, the temple was walked.
      Strength did not return all at once; it returned because they kept returning.
  - number: 9
    title: The Empire Within
    text: >-
      The last tablet is carved by every Magupta who ever lived: the empire was never the stones. It was the
      daily walk, the patient reach, the turning of the head towards the horizon. You have found their whole
      story because you have lived a piece of it. The island is yours now, explorer. Keep moving.
