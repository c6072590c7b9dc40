"""``python -m vkctask`` is the same as the ``vkc`` command."""

from vkctask.launch import main

if __name__ == "__main__":
    main()
